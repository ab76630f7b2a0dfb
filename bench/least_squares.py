"""Benchmark: least squares' rank-2 updates, their accuracy over long runs and the loop's speed (not a test).

Accuracy: after a streamed run, θ̂ and P of the updates against numpy's solve of the same sums, (M + wΛ)⁻¹
(r + wΛθ̂_0), θ̂'s error in units of its unit-noise 1σ √P_ii, at a horizon that ends 999 updates after a
re-solve; with λ = 1 and λ = 0.9999. Speed: ``Members.run`` of paper_300k in one process, the modes
interleaved round by round (streaming, with the rate output's sums, recording with no output, with one an
``imu`` interval), median and spread of ``--repeat`` rounds after a warm-up.

    .venv/bin/python -P bench/least_squares.py [--steps 5000999] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members

CONFIG = Path(__file__).resolve().parents[1] / "config"
FILES = (CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml")


def accuracy(steps: int, forgetting: float) -> tuple[float, float]:
    """(max |θ̂ − θ_exact| / √P_ii, max |P − P_exact| / √(P_ii P_jj)) after ``steps`` streamed steps."""
    cfg = LoopConfig.from_files(*FILES, overrides={"horizon": steps * 1e-3, "estimator.forgetting": forgetting})
    members = Members([cfg])
    members.run(prefetch=True)
    ls = members.ls
    exact, covariance = ls.solved(0)
    unit = np.sqrt(np.diag(covariance))
    return (float(np.max(np.abs(members.theta[0] - exact) / unit)),
            float(np.max(np.abs(ls.covariance[0] - covariance) / np.outer(unit, unit))))


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--steps", type=int, default=5_000_999, help="steps of the accuracy runs")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for forgetting in (1.0, 0.9999):
        theta, cov = accuracy(args.steps, forgetting)
        print(f"lambda = {forgetting:g}, {args.steps:,} steps: theta within {theta:.2e} of its unit-noise 1 sigma "
              f"of numpy's solve, P within {cov:.2e}")
    cfg = LoopConfig.from_files(*FILES, overrides={"horizon": 800.0})
    every = cfg.imu_periods
    modes: dict[str, dict[str, Any]] = {
        "streaming": {}, "streaming, output sums": {"mean_every": every},
        "recording, no output": {"record": True, "output_every": 0},
        "recording, one an imu interval": {"record": True, "output_every": every}}
    times: dict[str, list[float]] = {m: [] for m in modes}
    for round_ in range(args.repeat + 1):
        for mode, kwargs in modes.items():
            members = Members([cfg])
            start = time.perf_counter()
            members.run(prefetch=True, **kwargs)
            if round_:  # the first round loads the kernels
                times[mode].append(time.perf_counter() - start)
    print(f"\n{'Members.run, paper_300k, ' + format(cfg.steps, ',') + ' steps':44s} M steps/s (min–max)")
    for mode, ts in times.items():
        rates = [cfg.steps / t / 1e6 for t in ts]
        print(f"  {mode:42s} {statistics.median(rates):5.2f} ({min(rates):.2f}–{max(rates):.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
