"""Benchmark: the cost of one estimator step, gradient law vs least squares (not a test).

Both estimators are fed the same recorded closed-loop trajectory (a noisy ABC run) and timed
side by side, interleaved, median of ``--repeat`` passes; also the whole pure loop per method.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.reference import ReferenceTable
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
METHODS = {"gradient": {}, "least_squares": {"estimator.method": "least_squares",
                                             "correction.gamma": [100.0, 100.0, 100.0]}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    base = {"horizon": args.steps * 1e-3, "disturbance.noise_std": 1.0}
    cfgs = {m: LoopConfig.from_files(CONFIG, overrides={**base, **o}) for m, o in METHODS.items()}
    traj = simulate(cfgs["gradient"])
    ref = ReferenceTable(cfgs["gradient"].reference, cfgs["gradient"].dt)
    errs = [tracking_errors(x[:2], x[2:], ref.at_step(k), cfgs["gradient"].control_gains.c1).e2
            for k, x in enumerate(traj.state)]
    update_us: dict[str, list[float]] = {m: [] for m in METHODS}
    loop_rate: dict[str, list[float]] = {m: [] for m in METHODS}
    for _ in range(args.repeat):
        for method, cfg in cfgs.items():
            est = cfg.make_estimator()
            t0 = time.perf_counter()
            u_prev = None
            for k, x in enumerate(traj.state):
                est.update(x[:2], x[2:], errs[k], u_prev)
                est.estimate()
                est.stddev()
                u_prev = traj.control[k]
            update_us[method].append((time.perf_counter() - t0) / len(traj.state) * 1e6)
            t0 = time.perf_counter()
            simulate(cfg)
            loop_rate[method].append(cfg.steps / (time.perf_counter() - t0))
    print(f"{args.steps} steps, median of {args.repeat} interleaved passes")
    print(f"{'estimator':16s} {'update+estimate+stddev [us/step]':>34s} {'pure loop [steps/s]':>20s}")
    for method in METHODS:
        print(f"{method:16s} {statistics.median(update_us[method]):34.1f} {statistics.median(loop_rate[method]):20,.0f}"
              f"   (spread {min(update_us[method]):.1f}-{max(update_us[method]):.1f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
