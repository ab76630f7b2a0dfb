"""Where a live period goes: gyro_node's two threads apart, without ROS (not a test).

``LiveGyro`` runs its compiled loop in blocks of ``block_periods`` while a second thread tabulates the
blocks ahead (the reference, the noise draws). This times the two apart, each alone on the inputs of
``--blocks`` blocks: the tabulation (``Members.chunk_inputs``) and the compiled call (``Members.run_chunk`` on
inputs tabulated beforehand), in ns a control period, min / p25 / median over groups of 20 blocks (the first
group left out: the caches). The node's capacity is about 1e3 over the larger of the two when both threads
have a core each.

    .venv/bin/python -P bench/live_step.py                       # FTR at 300 K: z, then the triad
    .venv/bin/python -P bench/live_step.py --config config/abc.yaml config/gyros/paper_300k.yaml --axes z
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gyro_sim.core.parameters import ParameterError
from gyro_sim.loop.compiled import RateMeans
from gyro_sim.loop.live import LiveGyro
from gyro_sim.loop.members import recording_of
from gyro_sim.loop.schema import SCHEMA

CONFIG = Path(__file__).resolve().parents[1] / "config"
GROUP = 20
"""Blocks a timing group holds."""


def ns_per_period(seconds: list[float], periods: int) -> str:
    """The min / p25 / median of the groups' ns a period."""
    groups = np.array(seconds[GROUP:]).reshape(-1, GROUP).sum(axis=1) / (GROUP * periods) * 1e9
    return f"{groups.min():.0f} / {np.percentile(groups, 25):.0f} / {np.median(groups):.0f}"


def measure(files: list[Path], axes: list[str], temperature: float, blocks: int) -> str:
    """One configuration's row: tabulation and compiled call, ns a period."""
    values = SCHEMA.resolve({"noise.temperature": temperature, "gyro.axes": axes}.items(), SCHEMA.load_files(*files))
    gyro = LiveGyro(values)
    try:
        gyro.warm()
        members, block, n = gyro.members, gyro.block, gyro.members.count
        tabulate, inputs = [], []
        for i in range(blocks):
            start = time.perf_counter()
            inputs.append(members.chunk_inputs(i * block, (i + 1) * block))
            tabulate.append(time.perf_counter() - start)
        sums, counts, nothing = np.zeros(n), np.zeros(n, dtype=np.int64), recording_of(n, 0)
        run = []
        for chunk in inputs:
            means, written = np.empty((n, block // gyro.every + 1, 2)), np.zeros(n, dtype=np.int64)
            start = time.perf_counter()
            members.run_chunk(chunk, members.k + block, nothing, RateMeans(gyro.every, sums, counts, means, written))
            run.append(time.perf_counter() - start)
    finally:
        gyro.close()
    return (f"{' '.join(axes):6} {temperature:5.0f} K  block {block:5}  tabulation {ns_per_period(tabulate, block):>15}"
            f"  compiled call {ns_per_period(run, block):>15}  ns a period (min / p25 / median)")


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--config", nargs="+", type=Path, default=[CONFIG / "abc.yaml", CONFIG / "ftr.yaml"])
    parser.add_argument("--axes", nargs="+", default=["z", "xyz"], help="z, xyz, or any of x y z written together")
    parser.add_argument("--temperature", type=float, default=300.0, help="noise.temperature [K]")
    parser.add_argument("--blocks", type=int, default=400, help=f"blocks timed (a multiple of {GROUP}, > {GROUP})")
    args = parser.parse_args()
    if args.blocks <= GROUP or args.blocks % GROUP:
        parser.error(f"--blocks {args.blocks}: a multiple of {GROUP} above {GROUP}")
    print(" ".join(str(f) for f in args.config))
    for axes in args.axes:
        try:
            print(measure(args.config, list(axes), args.temperature, args.blocks), flush=True)
        except ParameterError as exc:  # a bad --axes, --temperature or file: one line, exit 2
            parser.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
