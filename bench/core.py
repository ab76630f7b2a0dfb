"""Benchmark: the compiled core beside the numpy core it replaced, side by side in one run (not a test).

Each configuration runs in a fresh process, the configurations interleaved round by round (the
machine's speed drifts ±30 % within minutes), median and spread of ``--repeat`` rounds. The
numpy core is the package as of ``NUMPY_CORE`` (the last commit before the compiled core),
extracted with ``git archive`` into a temporary directory; without that commit in the clone its
rows are left out.

Rows: one member with the gradient law and with least squares (``simulate``, noisy ABC, 40,000
steps, the first call's load excluded); the same with the next chunk's inputs tabulated in a
second thread (``prefetch``, as ``gyro_simulate`` runs); the laws alone (``advance`` with its
inputs tabulated beforehand: the floor of this code); the batch on one core (N = 1,000 × 2,000
steps, gradient law). Writes bench/core_results.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NUMPY_CORE = "c3296bb"
"""The last commit of the numpy core."""

CASES = ("gradient", "least_squares", "gradient_prefetch", "least_squares_prefetch", "gradient_laws_only",
         "least_squares_laws_only", "batch_1000")
NUMPY_CASES = ("gradient", "least_squares", "batch_1000")
STEPS = {"gradient": 2_000_000, "least_squares": 100_000, "batch_1000": 4_000}
NUMPY_STEPS = {"gradient": 20_000, "least_squares": 5_000, "batch_1000": 500}
"""The numpy core is ~1,000× slower: shorter runs (its rate does not depend on the length)."""


def measure(case: str, steps: int) -> float:
    """(Member-)steps per second of ``case`` in this process, after one short run that loads the kernels."""
    from gyro_sim.loop.config import LoopConfig

    config = ROOT / "config"
    files = [config / "abc.yaml"]
    method = case.split("_prefetch")[0].split("_laws_only")[0]
    if method == "least_squares":
        files.append(config / "scenarios" / "ls_noise.yaml")
    overrides = {"horizon": steps * 1e-3, "disturbance.noise_std": 1.0}
    if case == "batch_1000":
        from gyro_sim.loop.batch import simulate_batch

        cfgs = [LoopConfig.from_files(*files, overrides=overrides | {"disturbance.seed": s}) for s in range(1000)]
        simulate_batch(cfgs[:2])
        t = time.perf_counter()
        simulate_batch(cfgs)
        return 1000 * steps / (time.perf_counter() - t)
    cfg = LoopConfig.from_files(*files, overrides=overrides)
    short = LoopConfig.from_files(*files, overrides=overrides | {"horizon": 0.01})
    try:
        from gyro_sim.loop.members import Members
    except ImportError:  # the numpy core
        from gyro_sim.loop.simulate import simulate

        simulate(short)
        t = time.perf_counter()
        simulate(cfg)
        return steps / (time.perf_counter() - t)
    Members([short]).run(record=True)
    if case.endswith("_laws_only"):
        spent = [0.0]
        timed_members = Members([cfg])
        advance = timed_members.advance

        def timed(*args: object) -> None:
            t0 = time.perf_counter()
            advance(*args)
            spent[0] += time.perf_counter() - t0

        timed_members.advance = timed
        timed_members.run(chunk=65_536)
        return steps / spent[0]
    m = Members([cfg])
    t = time.perf_counter()
    m.run(record=False, chunk=65_536, prefetch=case.endswith("_prefetch"))
    return steps / (time.perf_counter() - t)


def numpy_core(tmp: Path) -> Path | None:
    """The numpy core's packages under ``tmp``, or None if the commit is not in this clone."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", NUMPY_CORE, "gyro_sim", "gyro_controller",
                              "gyro_estimator"], capture_output=True)
    if archive.returncode != 0:
        return None
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
    return tmp


def run(case: str, path: Path, steps: int) -> float:
    code = (f"import sys; sys.path.insert(0, {str(path)!r}); sys.path.insert(1, {str(ROOT)!r}); "
            f"from bench.core import measure; print(measure({case!r}, {steps}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/")
    if out.returncode != 0:
        raise RuntimeError(f"{case}: {out.stderr[-2000:]}")
    return float(out.stdout.split()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = numpy_core(Path(tmp))
        jobs = [(f"compiled {c}", c, ROOT, STEPS[c.split("_prefetch")[0].split("_laws_only")[0]]) for c in CASES]
        if old is None:
            print(f"(commit {NUMPY_CORE} is not in this clone: no numpy rows)", file=sys.stderr)
        else:
            jobs += [(f"numpy {c}", c, old, NUMPY_STEPS[c]) for c in NUMPY_CASES]
        rates: dict[str, list[float]] = {label: [] for label, *_ in jobs}
        for i in range(args.repeat):
            for label, case, path, steps in jobs:
                rates[label].append(run(case, path, steps))
                print(f"  round {i + 1} {label:36s} {rates[label][-1]:14,.0f}", file=sys.stderr, flush=True)
    med = {label: statistics.median(r) for label, r in rates.items()}
    print(f"\nmedian of {args.repeat} interleaved rounds, (member-)steps/s; ratio to the numpy core in the same run")
    print(f"{'configuration':38s} {'median':>14s} {'min-max':>27s} {'ns/step':>8s} {'x numpy':>8s}")
    for label, r in rates.items():
        case = label.split(" ", 1)[1]
        base = med.get(f"numpy {case.split('_prefetch')[0].split('_laws_only')[0]}")
        ratio = f"{med[label] / base:8.0f}" if base and label.startswith("compiled") else f"{'':8s}"
        print(f"{label:38s} {med[label]:14,.0f} {min(r):13,.0f}-{max(r):<13,.0f} {1e9 / med[label]:8.1f} {ratio}")
    Path(__file__).with_name("core_results.json").write_text(json.dumps({"median": med, "runs": rates}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
