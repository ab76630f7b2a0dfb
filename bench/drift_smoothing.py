"""Benchmark: what the temperature drift adds to the ARW, held jumps against a smooth die (not a test).

For each of least squares and the gradient law (the datasheet's setups, ``gyro_characterize``'s static
run at 300 K), the rate output at 100 Hz over ``--seconds`` of physical time, fitted as
``output_allan`` does, with: no drift; the Gauss–Markov drift of ``--drift-std`` K held 1 ms
(``drift.thermal_time`` 0); the same environment through a die of thermal time τ_th
(``--thermal-time``). The thermal noise's draws are the same in every run (its stream does not depend on
the drift's), so the ratios to the drift-free ARW are side by side. Prints a markdown table.

    python bench/drift_smoothing.py [--seconds 20] [--drift-std 0.1] [--thermal-time 1 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.characterize import ALLAN_IMU_RATE, Setup, allan_config
from gyro_sim.tools.figures_of_merit import output_allan


def arw(cfg: LoopConfig) -> tuple[float, float]:
    """(ARW [°/√h] of the rate output, wall time [s])."""
    members = Members([cfg])
    chunks: list[np.ndarray] = []
    start = time.perf_counter()
    members.run(chunk=65_536, mean_every=cfg.imu_periods,
                on_chunk=lambda _, samples: chunks.append(samples[0, :, 0].copy()))
    wall = time.perf_counter() - start
    rate = np.concatenate(chunks) * cfg.physical.omega0
    return output_allan(rate, ALLAN_IMU_RATE, cfg).arw_deg_sqrt_h, wall


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--drift-std", type=float, default=0.1)
    parser.add_argument("--thermal-time", type=float, nargs="+", default=[1.0, 5.0])
    parser.add_argument("--methods", nargs="+", default=["least_squares", "gradient"])
    args = parser.parse_args()
    print(f"{args.seconds:g} s at 300 K, drift σ = {args.drift_std:g} K (τ from the configuration)\n")
    print("| method | drift | ARW [°/√h] | / drift-free | wall [s] |\n|---|---|---|---|---|")
    for method in args.methods:
        setup = Setup.of(method)
        base = allan_config(setup, args.seconds, 300.0, 0.0)
        free, wall = arw(base)
        print(f"| {method} | none | {free:.4g} | 1 | {wall:.0f} |", flush=True)
        for thermal_time in (0.0, *args.thermal_time):
            cfg = LoopConfig.from_files(*setup.files, overrides={
                **base.values, "drift.temperature_std": args.drift_std, "drift.thermal_time": thermal_time})
            value, wall = arw(cfg)
            label = "held 1 ms (τ_th 0)" if thermal_time == 0.0 else f"smooth, τ_th {thermal_time:g} s"
            print(f"| {method} | {label} | {value:.4g} | {value / free:.3f} | {wall:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
