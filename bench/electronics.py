"""Benchmark: the loop behind a pick-off (estimator 'kalman'), measured (not a test).

For each pick-off level: the 1σ's calibration (RMS of (Ω̂ − Ω)/1σ of the rate output each 1 ms over
``--seeds`` seeds of ``--calibration`` s), and the ARW of one ``--seconds`` s run at 100 Hz (``output_allan``)
against the limit through the pick-off (``run_arw_limit``), at 300 K on config/abc.yaml's true plant.
Then the speed: steps/s of the Kalman loop, of least squares and of the gradient law at 300 K, one
member each, side by side in this process (three rounds: medians and spread).

    python bench/electronics.py [--seconds 10] [--seeds 8] [--calibration 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import run_arw_limit
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.figures_of_merit import output_allan

ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
LEVELS = (1e-15, 1e-14, 1e-13)


def config(position_noise: float, **overrides: object) -> LoopConfig:
    """config/abc.yaml at 300 K; behind a pick-off of ``position_noise`` (0: least squares on the exact state)."""
    base: dict[str, object] = {"noise.temperature": 300.0}
    if position_noise > 0.0:
        base |= {"estimator.method": "kalman", "readout.position_noise": position_noise}
    else:
        base |= {"estimator.method": "least_squares", "correction.gamma": [100.0] * 3}
    return LoopConfig.from_files(ABC, overrides={**base, **overrides})


def output(cfgs: list[LoopConfig], every: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(rate, 1σ) [rad/s] every ``every`` periods per member, and the wall time [s]."""
    members = Members(cfgs)
    chunks: list[np.ndarray] = []
    start = time.perf_counter()
    members.run(chunk=65_536, mean_every=every, on_chunk=lambda _, samples: chunks.append(samples.copy()))
    wall = time.perf_counter() - start
    out = np.concatenate(chunks, axis=1) * cfgs[0].physical.omega0
    return out[:, :, 0], out[:, :, 1], wall


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--calibration", type=float, default=1.0)
    args = parser.parse_args()
    print("| pick-off [m/√Hz] | RMS (Ω̂ − Ω)/1σ, per seed | limit [°/√h] | ARW [°/√h] (68 %) | ARW / limit |\n"
          "|---|---|---|---|---|")
    for level in LEVELS:
        cfgs = [config(level, horizon=args.calibration * 1000.0, **{"disturbance.seed": s}) for s in range(args.seeds)]
        rate, sd, _ = output(cfgs, 1000)
        z = (rate[:, 10:] - 10.0) / sd[:, 10:]
        per_seed = np.sqrt(np.mean(z**2, axis=1))
        cfg = config(level, horizon=args.seconds * 1000.0, **{"imu.rate": 100.0})
        rate, _, _ = output([cfg], cfg.imu_periods)
        result = output_allan(rate[0], 100.0, cfg)
        limit = (run_arw_limit(cfg) or 0.0) * DEG_PER_ROOT_HOUR
        low, high = result.arw_interval_deg_sqrt_h
        print(f"| {level:g} | {np.sqrt(np.mean(z**2)):.3f} ({per_seed.min():.2f}–{per_seed.max():.2f}) | {limit:.4g} "
              f"| {result.arw_deg_sqrt_h:.4g} ({low:.3g}–{high:.3g}) | {result.arw_deg_sqrt_h / limit:.3f} |",
              flush=True)
    names = ("kalman (1e-14)", "least_squares (exact state)", "gradient (exact state)")
    speeds: dict[str, list[float]] = {name: [] for name in names}
    horizon = 2000.0
    for _ in range(3):
        for name in speeds:
            if name.startswith("gradient"):
                cfg = LoopConfig.from_files(ABC, overrides={"noise.temperature": 300.0, "horizon": horizon})
            else:
                cfg = config(1e-14 if name.startswith("kalman") else 0.0, horizon=horizon)
            _, _, wall = output([cfg], 1000)
            speeds[name].append(cfg.steps / wall)
    print("\n| loop (300 K, one member, 2 × 10⁶ steps) | M steps/s, median (range of 3) | / gradient |\n|---|---|---|")
    gradient = float(np.median(speeds["gradient (exact state)"]))
    for name, values in speeds.items():
        median = float(np.median(values))
        spread = f"{min(values) / 1e6:.2f}–{max(values) / 1e6:.2f}"
        print(f"| {name} | {median / 1e6:.2f} ({spread}) | {median / gradient:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
