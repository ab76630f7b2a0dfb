"""Benchmark: the compiled loop of this tree beside an older commit's, side by side in one run (not a test).

The older commit's packages are extracted with ``git archive`` into a temporary directory; each side
compiles into a numba cache of its own first (not timed). Then every case runs in a fresh process,
the two sides and the cases interleaved round by round (the machine's speed drifts ±30 % within
minutes): ``gyro_simulate``'s own "N steps in S s" for one member, and the batch of 1,000 members on
one core. Prints the median and the spread of ``--repeat`` rounds and the ratio of the medians.

    python bench/against.py [--commit 8930e54] [--repeat 3]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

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


def cases(tmp: Path) -> dict[str, list[str]]:
    """Case name → gyro_simulate's arguments (or the batch script's)."""
    hot = tmp / "300k.yaml"
    hot.write_text("/**:\n  ros__parameters:\n    noise:\n      temperature: 300.0\n")
    abc, ftr, paper = str(CONFIG / "abc.yaml"), str(CONFIG / "ftr.yaml"), str(CONFIG / "gyros" / "paper_300k.yaml")
    return {
        "gradient, 2e7 steps": [abc, "--horizon", "20000"],
        "least squares 300 K, 1.04e6 steps (streaming)": [paper, "--horizon", "1040"],
        "least squares 300 K, 8e5 steps (recording)": [paper, "--horizon", "800"],
        "gradient, 4.4e5 steps (recording)": [abc, "--horizon", "440"],
        "FTR 300 K, 5e6 steps, --rate-out": [abc, ftr, str(hot), "--horizon", "5000", "--rate-out", "/dev/null"],
        "batch of 1,000 (gradient, noise), member-steps": ["batch", abc],
    }


def measure(root: Path, cache: Path, args: list[str]) -> float:
    """Steps per second of one case in a fresh process importing the packages under ``root``."""
    env = {"PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"}
    argv = ([sys.executable, "-P", "-c", BATCH, args[1]] if args[0] == "batch"
            else [sys.executable, "-P", "-m", "gyro_sim.tools.simulate", *args, "--quiet"])
    out = subprocess.run(argv, capture_output=True, text=True, cwd="/", env=env, check=True).stdout
    found = re.search(r"(\d+) steps in ([0-9.]+) s", out)
    if found is None:
        raise RuntimeError(f"no timing in: {out[-500:]}")
    return int(found.group(1)) / float(found.group(2))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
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
                measure(root, cache, case)
        rates: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeat):
            for name, case in table.items():
                for side, (root, cache) in sides.items():
                    rates.setdefault((name, side), []).append(measure(root, cache, case))
    print(f"| case | {args.commit}, steps/s | this tree, steps/s | × |")
    print("|---|---:|---:|---:|")
    for name in table:
        old_r, new_r = rates[(name, args.commit)], rates[(name, "this tree")]
        print(f"| {name} | {_fmt(old_r)} | {_fmt(new_r)} | {statistics.median(new_r) / statistics.median(old_r):.2f} |")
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


def _fmt(values: list[float]) -> str:
    return f"{statistics.median(values) / 1e6:.2f} M ({min(values) / 1e6:.2f}–{max(values) / 1e6:.2f} M)"


if __name__ == "__main__":
    raise SystemExit(main())
