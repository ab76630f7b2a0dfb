"""Benchmark: issue 32's targets, this tree beside an older commit's, side by side in one run (not a test).

The older commit's packages are extracted with ``git archive`` into a temporary directory; each side
compiles into a numba cache of its own first (not timed). Then every case runs in a fresh process,
the two sides and the cases interleaved round by round (the machine's speed drifts ±30 % within
minutes): ``gyro_simulate``'s own "N steps in S s" for one member, the batch of 1,000 members on
one core, the paper study's stepping (the scenarios of config/scenarios, kernels loaded first), the
three nodes' kernel load from the cache, and the whole core's compile into an empty cache
(``python -m gyro_sim.loop.warmup``). Prints one table: the median and spread of ``--repeat`` rounds,
the ratio of the medians, the target and whether this tree's median meets it.

    python bench/against.py [--commit 8930e54] [--repeat 3]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
BATCH = """
import sys, time
from gyro_sim.loop.batch import simulate_batch
from gyro_sim.loop.config import LoopConfig
cfgs = [LoopConfig.from_files(sys.argv[1], overrides={"horizon": 4.0, "disturbance.noise_std": 1.0,
                                                      "disturbance.seed": s}) for s in range(1000)]
simulate_batch(cfgs[:2])
t = time.perf_counter()
simulate_batch(cfgs)
print(f"{1000 * 4000} steps in {time.perf_counter() - t:.4f} s")
"""
STUDY = """
import sys, time
from pathlib import Path
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
config = Path(sys.argv[1])
paths = sorted((config / "scenarios").glob("*.yaml"))
for path in paths:  # the kernels loaded, not timed
    simulate(LoopConfig.from_files(config / "abc.yaml", path, overrides={"horizon": 0.01}))
cfgs = [LoopConfig.from_files(config / "abc.yaml", path) for path in paths]
t = time.perf_counter()
for cfg in cfgs:
    simulate(cfg)
print(f"{sum(cfg.steps for cfg in cfgs)} steps in {time.perf_counter() - t:.4f} s")
"""
LOAD = """
import sys, time
t0 = time.perf_counter()
from gyro_sim.loop import warmup
from gyro_sim.loop.config import LoopConfig
cfg = LoopConfig.from_files(sys.argv[1])
loads = []
for node in (warmup.plant, warmup.controller, warmup.estimator):
    t = time.perf_counter()
    node(cfg)
    loads.append(time.perf_counter() - t)
print(f"load {max(loads):.4f} s")
"""


class Case(NamedTuple):
    """One row: what runs, its unit, and the target this tree's median is held to."""

    args: list[str]
    unit: str
    """"steps/s" (higher is better) or "s" (lower is better)."""
    target: float | None = None


def cases(tmp: Path) -> dict[str, Case]:
    """Case name → gyro_simulate's arguments (or a script's: "batch", "study", "load", "compile")."""
    hot = tmp / "300k.yaml"
    hot.write_text("/**:\n  ros__parameters:\n    noise:\n      temperature: 300.0\n")
    abc, ftr, paper = str(CONFIG / "abc.yaml"), str(CONFIG / "ftr.yaml"), str(CONFIG / "gyros" / "paper_300k.yaml")
    return {
        "gradient, 2e7 steps": Case([abc, "--horizon", "20000"], "steps/s", 25e6),
        "least squares 300 K, 1.04e6 steps (streaming)": Case([paper, "--horizon", "1040"], "steps/s", 2e6),
        "least squares 300 K, 8e5 steps (recording)": Case([paper, "--horizon", "800"], "steps/s"),
        "gradient, 4.4e5 steps (recording)": Case([abc, "--horizon", "440"], "steps/s"),
        "FTR 300 K, 5e6 steps, --rate-out": Case([abc, ftr, str(hot), "--horizon", "5000", "--rate-out",
                                                  "/dev/null"], "steps/s", 5e6),
        "batch of 1,000 (gradient, noise), member-steps": Case(["batch", abc], "steps/s", 15e6),
        "the paper study's stepping (config/scenarios)": Case(["study", str(CONFIG)], "s", 1.0),
        "a node's kernels from the cache (the slowest of three)": Case(["load", abc], "s", 1.5),
        "the whole core compiled into an empty cache": Case(["compile"], "s", 40.0),
    }


SCRIPTS = {"batch": BATCH, "study": STUDY, "load": LOAD}


def measure(root: Path, cache: Path, args: list[str]) -> float:
    """Steps per second (or seconds) of one case in a fresh process importing the packages under ``root``."""
    env = {"PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"}
    if args[0] == "compile":
        with tempfile.TemporaryDirectory() as empty:
            env["NUMBA_CACHE_DIR"] = empty
            t = time.perf_counter()
            subprocess.run([sys.executable, "-P", "-m", "gyro_sim.loop.warmup"], capture_output=True, cwd="/",
                           env=env, check=True)
            return time.perf_counter() - t
    argv = ([sys.executable, "-P", "-c", SCRIPTS[args[0]], *args[1:]] if args[0] in SCRIPTS
            else [sys.executable, "-P", "-m", "gyro_sim.tools.simulate", *args, "--quiet"])
    out = subprocess.run(argv, capture_output=True, text=True, cwd="/", env=env, check=True).stdout
    if args[0] == "load":
        return float(out.split()[-2])
    found = re.search(r"(\d+) steps in ([0-9.]+) s", out)
    if found is None:
        raise RuntimeError(f"no timing in: {out[-500:]}")
    return float(found.group(2)) if args[0] == "study" else int(found.group(1)) / float(found.group(2))


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--commit", default="8930e54")
    parser.add_argument("--repeat", type=_rounds, default=3, help="interleaved rounds (>= 1)")
    args = parser.parse_args()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.commit, "gyro_sim", "gyro_controller",
                              "gyro_estimator"], capture_output=True)
    if archive.returncode != 0:
        print(f"against.py: error: --commit {args.commit!r} is not a commit of this clone with the packages",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        old = tmp / "old"
        old.mkdir()
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive.stdout, check=True)
        sides = {args.commit: (old, tmp / "cache-old"), "this tree": (ROOT, tmp / "cache-new")}
        table = cases(tmp)
        for root, cache in sides.values():  # compile once per side, not timed
            for case in table.values():
                if case.args[0] != "compile":
                    measure(root, cache, case.args)
        values: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeat):
            for name, case in table.items():
                for side, (root, cache) in sides.items():
                    values.setdefault((name, side), []).append(measure(root, cache, case.args))
    print(f"| case | {args.commit} | this tree | × | target | met |")
    print("|---|---:|---:|---:|---|---|")
    for name, case in table.items():
        old_v, new_v = values[(name, args.commit)], values[(name, "this tree")]
        ratio = statistics.median(new_v) / statistics.median(old_v)
        target, met = "", ""
        if case.target is not None:
            higher = case.unit == "steps/s"
            target = f"{'≥' if higher else '≤'} {_value(case.target, case.unit)}"
            met = "met" if (statistics.median(new_v) >= case.target) == higher else "not met"
        print(f"| {name} | {_fmt(old_v, case.unit)} | {_fmt(new_v, case.unit)} | {ratio:.2f} | {target} | {met} |")
    # least squares at horizon 800 (recording) no longer than at 1,040 (streaming): their seconds
    seconds = {side: [steps / rate for steps, rate in
                      ((8e5, statistics.median(values[("least squares 300 K, 8e5 steps (recording)", side)])),
                       (1.04e6, statistics.median(values[("least squares 300 K, 1.04e6 steps (streaming)",
                                                          side)])))] for side in sides}
    short, long = seconds["this tree"]
    print(f"| least squares: horizon 800's seconds against 1,040's | {seconds[args.commit][0]:.2f} against "
          f"{seconds[args.commit][1]:.2f} | {short:.2f} against {long:.2f} | | no longer | "
          f"{'met' if short <= long else 'not met'} |")
    return 0


def _rounds(text: str) -> int:
    """``--repeat``: a whole number >= 1 (argparse prints the usage and this message, exit 2)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return value


def _value(value: float, unit: str) -> str:
    return f"{value / 1e6:.2f} M" if unit == "steps/s" else f"{value:.2f} s"


def _fmt(values: list[float], unit: str) -> str:
    return (f"{_value(statistics.median(values), unit)} ({_value(min(values), unit)}–"
            f"{_value(max(values), unit)})")


if __name__ == "__main__":
    raise SystemExit(main())
