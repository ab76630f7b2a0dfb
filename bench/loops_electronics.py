"""Benchmark: the loops compared again behind the electronics (issue 33), measured (not a test).

Each loop on config/abc.yaml's true plant (+20 % off the nominal) at 300 K, 10 rad/s, one ``--seconds`` s
run per row: with perfect sensors (ABC + gradient, ABC + least squares, FTR + the demodulator) and behind a
pick-off of 1e-14 and 1e-13 m/√Hz with a 20-bit ADC (ABC and FTR on the Kalman filter), the front end
clean, with y's delay 1 ns longer than x's (not calibrated), or with ``--flicker`` s of 1/f delay
(``readout.delay_flicker``). Per row: the ARW limit of the run (``run_arw_limit``), the ARW of the rate
output each 1 ms from its start-up on (``output_allan``) and the bias: the mean output past the start-up
less the true rate and the zero-rate output the loop cannot see (FTR's (D_xy − D0_xy)/2), in °/h.

    python bench/loops_electronics.py [--seconds 10] [--flicker 1e-11]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import run_arw_limit
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.figures_of_merit import allan_start_samples, output_allan

CONFIG = Path(__file__).resolve().parents[1] / "config"
DEG_PER_HOUR = 180.0 / np.pi * 3600.0
EXACT = {
    "ABC + gradient": ([CONFIG / "abc.yaml"], {"noise.temperature": 300.0, "estimator.method": "gradient"}),
    "ABC + least squares": ([CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml"], {}),
    "FTR": ([CONFIG / "abc.yaml", CONFIG / "ftr.yaml"], {"noise.temperature": 300.0}),
}
MEASURED = {
    "ABC + Kalman": [CONFIG / "abc.yaml", CONFIG / "gyros" / "good_front_end.yaml"],
    "FTR + Kalman": [CONFIG / "abc.yaml", CONFIG / "gyros" / "good_front_end.yaml", CONFIG / "ftr_pickoff.yaml"],
}


def row(files: list[Path], overrides: dict[str, object], seconds: float) -> tuple[float, float, float, float]:
    """(limit, ARW [°/√h], bias [°/h], the bias' 1σ: ARW/√(the mean's span) [°/h]) of one run."""
    cfg = LoopConfig.from_files(*files, overrides={"horizon": seconds * 1000.0, **overrides})
    members = Members([cfg])
    chunks: list[np.ndarray] = []
    members.run(chunk=65_536, mean_every=1000, on_chunk=lambda _, samples: chunks.append(samples.copy()))
    rate = np.concatenate(chunks, axis=1)[0, :, 0] * cfg.physical.omega0
    result = output_allan(rate, 1000.0, cfg)
    zero_rate_output = 0.0
    if cfg.law.name == "ftr":
        zero_rate_output = (cfg.plant.damping[0, 1] - cfg.nominal.damping[0, 1]) / 2.0 * cfg.physical.omega0
    start = allan_start_samples(cfg, 1000.0)
    bias = (float(np.mean(rate[start:])) - cfg.plant.omega_z * cfg.physical.omega0 - zero_rate_output) * DEG_PER_HOUR
    limit = (run_arw_limit(cfg) or float("nan")) * DEG_PER_ROOT_HOUR
    span_h = (len(rate) - start) / 1000.0 / 3600.0
    return limit, result.arw_deg_sqrt_h, bias, result.arw_deg_sqrt_h / np.sqrt(span_h)


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--flicker", type=float, default=1e-11, help="readout.delay_flicker of the flicker rows [s]")
    args = parser.parse_args()
    print(f"{args.seconds:g} s per row, 300 K, 10 rad/s; bias = mean output past the start-up − Ω_z − ZRO\n")
    print("| loop | pick-off [m/√Hz] | front end | limit [°/√h] | ARW [°/√h] | ARW / limit | bias [°/h] (1σ) |\n"
          "|---|---|---|---|---|---|---|")
    for name, (files, overrides) in EXACT.items():
        limit, arw, bias, sd = row(files, overrides, args.seconds)
        print(f"| {name} | 0 (exact state) | — | {limit:.3g} | {arw:.3g} | {arw / limit:.2f} "
              f"| {bias:+.3g} ({sd:.2g}) |", flush=True)
    fronts = {"clean": {}, "1 ns mismatch": {"readout.delay_mismatch": 1e-9},
              f"flicker {args.flicker:g} s": {"readout.delay_flicker": args.flicker}}
    for level in (1e-14, 1e-13):
        for name, files in MEASURED.items():
            for front, overrides in fronts.items():
                limit, arw, bias, sd = row(files, {"readout.position_noise": level, **overrides}, args.seconds)
                print(f"| {name} | {level:g} | {front} | {limit:.3g} | {arw:.3g} | {arw / limit:.2f} "
                      f"| {bias:+.4g} ({sd:.2g}) |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
