"""Benchmark: every speed target of the compiled core, measured in one run, beside the numpy core's figure.

Runs ``bench/core.py`` (compiled and numpy core side by side), ``bench/floor.py`` (the graph against
the transport's floor) and ``bench/montecarlo.py`` (the batch, threads and Dask, the command line),
each in its own process one after the other, then the robustness study of ``make run``; with
``--long`` also 10⁹ steps through ``gyro_simulate --rate-out`` (wall time and peak RSS), with
``--make`` ``make run`` and ``make test`` of a clean clone (its venv built first, not timed). Prints
one table: the target, what it asks, what was measured, the numpy core's figure from the same run
where there is one, met or not.

    python bench/targets.py [--repeat 3] [--long] [--make]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"


# What `make` exports: the venv is the ROS prefix (bench/loop.py starts the nodes from it).
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")
# A domain of its own: the floor's and the graph's nodes must not hear another run on this machine.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randrange(150, 230)))


def run(*args: str) -> None:
    """Run a bench script of this folder (its table goes to this terminal)."""
    subprocess.run([sys.executable, *args], check=True, cwd=ROOT)


def timed_child(argv: list[str], cwd: Path = ROOT) -> tuple[float, float]:
    """(wall time [s], peak RSS [MiB]) of a child process, from wait4."""
    t = time.perf_counter()
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{argv[0]} exited {os.waitstatus_to_exitcode(status)}")
    return wall, usage.ru_maxrss / 1024


def robustness_seconds() -> float:
    """Wall time of ``make run``'s robustness study (config/montecarlo/robustness.yaml, default workers)."""
    code = ("import sys, time, tempfile; from pathlib import Path; "
            "from gyro_sim.tools.reproduce import robustness_study; from gyro_sim.montecarlo.run import "
            "default_workers; t = time.perf_counter(); robustness_study(Path(sys.argv[1]), "
            "Path(tempfile.mkdtemp()), None, 500, default_workers()); print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "config")], capture_output=True, text=True,
                         check=True, cwd="/")
    return float(out.stdout.split()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--long", action="store_true", help="also 10^9 steps through gyro_simulate (~1-2 min)")
    parser.add_argument("--make", action="store_true", help="also make run and make test of a clean clone (~15 min)")
    args = parser.parse_args()
    repeat = str(args.repeat)
    run(str(BENCH / "core.py"), "--repeat", repeat)
    run(str(BENCH / "floor.py"), "--repeat", repeat)
    run(str(BENCH / "montecarlo.py"), "--repeat", repeat)
    core = json.loads((BENCH / "core_results.json").read_text())["median"]
    floor = json.loads((BENCH / "floor_results.json").read_text())["median"]
    mc = json.loads((BENCH / "montecarlo_results.json").read_text())
    robust = robustness_seconds()
    study = mc["study"]
    # (target, ">=" or "<=", its bound, measured, note, the numpy core's figure): met is derived, never typed
    rows: list[tuple[str, str, float, float, str, str]] = [
        ("one member, gradient law [M steps/s]", ">=", 10, core["compiled gradient_prefetch"] / 1e6,
         f"{core['compiled gradient'] / 1e6:.2f} single thread", f"{core.get('numpy gradient', 0) / 1e6:.4f}"),
        ("one member, least squares [M steps/s]", ">=", 0.5, core["compiled least_squares"] / 1e6, "",
         f"{core.get('numpy least_squares', 0) / 1e6:.4f}"),
        ("batch of 1,000, one core [M member-steps/s]", ">=", 30, core["compiled batch_1000"] / 1e6, "",
         f"{core.get('numpy batch_1000', 0) / 1e6:.3f}"),
        ("2,000 × 40,000 on two workers [× one]", ">=", 1.8, study["1 thread"] / study["2 threads"],
         f"threads; Dask {study['1 thread'] / study['LocalCluster 2 workers']:.2f}", ""),
        ("1,000 × 40,000 from the command line [s]", "<=", 5, mc["cli_1000x40000_s"], "", ""),
        ("the robustness study of make run [s]", "<=", 20, robust, "", ""),
        ("graph, one process [× its floor]", ">=", 0.5, floor["graph, one process"] / floor["one process"], "", ""),
        ("graph, three processes [× its floor]", ">=", 0.8, floor["graph, three processes"] / floor["two cores"],
         "", ""),
    ]
    if args.long:
        with tempfile.TemporaryDirectory() as tmp:
            wall, rss = timed_child([str(Path(sys.prefix) / "lib" / "gyro_loop" / "gyro_simulate"), "--horizon", "1e6",
                                     "--rate-out", str(Path(tmp) / "rate.csv")])
        rows.append(("10^9 steps, gyro_simulate --rate-out [s]", "<=", 180, wall, f"peak RSS {rss:.0f} MiB", ""))
    if args.make:
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run(["git", "clone", "-q", str(ROOT), tmp], check=True)
            subprocess.run(["make", "install"], cwd=tmp, check=True, stdout=subprocess.DEVNULL)  # not timed
            for target, bound in (("run", 120), ("test", 240)):
                wall, _ = timed_child(["make", target], cwd=Path(tmp))
                rows.append((f"make {target} (venv built) [s]", "<=", bound, wall, "", ""))
    print(f"\nthe targets of issue 20, {time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.2f} at the end")
    print(f"{'target':46s} {'asks':>7s} {'measured':>10s}  {'numpy core':>11s}  met  note")
    for name, op, bound, value, note, numpy in rows:
        met = value >= bound if op == ">=" else value <= bound
        print(f"{name:46s} {f'{op} {bound:g}':>7s} {value:10.3g}  {numpy:>11s}  {'yes' if met else 'NO ':3s}  {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
