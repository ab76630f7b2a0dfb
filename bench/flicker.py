"""Benchmark: the bias instability of a run with the front end's flicker against the floor the model predicts.

The prediction: the rate moves by S·δτ(t) (test/test_flicker.py), S the loop's response to a static
``readout.delay_mismatch`` (two 2 s runs, the same seed, ±0 and +100 ps), so its flicker floor is |S|·σ_f
(σ_f = ``readout.delay_flicker``, on ``flicker_adev``'s plateau) and its bias instability |S|·σ_f / 0.664.
The run: ABC + the Kalman filter behind a 1e-14 m/√Hz pick-off at 300 K, ``--seconds`` of physical time, the
rate output's means at 100 Hz, read by the tools' one Allan procedure (``output_allan``: the start-up left out).

Why the ratio is not 1 (``--steps``): a step of the mismatch put in place of the generator (a stimulus; the loop
is the real one) at t_s moves Ω̂ at once by ~−0.7 S, opposite to the static bias, and the filter's static D̂, K̂
bring it to S over a time of the order of t_s (the same curve in t/t_s for t_s = 2 s and 20 s).

    .venv/bin/python -P bench/flicker.py [--seconds 1000] [--floor 1e-11] [--seed 0] [--steps]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gyro_sim.core.drift import DRIFT_PERIODS
from gyro_sim.core.flicker import flicker_adev
from gyro_sim.loop import members
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.figures_of_merit import output_allan

ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
BEHIND = {"noise.temperature": 300.0, "estimator.method": "kalman", "readout.position_noise": 1e-14}
DEG_H = 180.0 / np.pi * 3600.0
"""°/h per rad/s."""


def rate_means(seconds: float, every: int, **overrides: object) -> tuple[np.ndarray, LoopConfig, float]:
    """The rate output's means [rad/s] over ``every`` periods, the run's configuration, its wall time [s]."""
    cfg = LoopConfig.from_files(ABC, overrides={**BEHIND, "horizon": seconds * 1000.0, **overrides})
    chunks: list[np.ndarray] = []
    start = time.perf_counter()
    Members([cfg]).run(mean_every=every, prefetch=True, on_chunk=lambda _, s: chunks.append(s.copy()))
    return np.concatenate(chunks, axis=1)[0, :, 0] * cfg.physical.omega0, cfg, time.perf_counter() - start


class Step:
    """A step of the mismatch by ``DELTA`` at ``AT`` [s] (``FlickerStream``'s interface), for ``step_response``."""

    AT, DELTA = 0.0, 1e-10

    def __init__(self, floor: float, sample_time: float, seed: int) -> None:
        self._period = sample_time / DRIFT_PERIODS

    def block_into(self, start: int, stop: int, out: np.ndarray) -> None:
        """The mismatch's extra delay [s] in periods start … stop − 1."""
        out[:] = np.where(np.arange(start, stop) * self._period >= self.AT, self.DELTA, 0.0)


def step_response(at: float, sensitivity: float) -> None:
    """Print Ω̂'s response to a 100 ps step of the mismatch at ``at`` [s], in units of the static S·δ."""
    base, cfg, _ = rate_means(3 * at, 10_000)
    generator, members.FlickerStream = members.FlickerStream, Step  # type: ignore[misc]
    Step.AT = at
    try:
        stepped, _, _ = rate_means(3 * at, 10_000, **{"readout.delay_flicker": 1e-10})
    finally:
        members.FlickerStream = generator  # type: ignore[misc]
    response = (stepped - base) / (sensitivity * Step.DELTA)
    t = (np.arange(len(response)) + 1) * 10_000 * cfg.dt / cfg.physical.omega0
    cells = []
    for after in (0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 1.5, 2.0):
        i = int(np.searchsorted(t, at * (1 + after)))
        cells.append(f"{1 + after:g} t_s: {response[i - 5:i + 5].mean():+.3f}")
    print(f"step at t_s = {at:g} s, Ω̂ / (S δ): " + ", ".join(cells))


def main() -> None:
    """Print S, the predicted floor and bias instability, and the run's Allan figures."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1000.0)
    parser.add_argument("--floor", type=float, default=1e-11, help="readout.delay_flicker [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", action="store_true", help="the response to a step of the mismatch, and stop")
    args = parser.parse_args()
    seed = {"disturbance.seed": args.seed}
    base, _, _ = rate_means(2.0, 100_000, **seed)
    static, _, _ = rate_means(2.0, 100_000, **seed, **{"readout.delay_mismatch": 1e-10})
    sensitivity = float(np.mean(static[5:] - base[5:])) / 1e-10
    print(f"S = {sensitivity:.4g} rad/s per s = {sensitivity * DEG_H * 1e-9:.4g} °/h per ns of delay mismatch")
    if args.steps:
        for at in (2.0, 20.0):
            step_response(at, sensitivity)
        return
    taus = np.array([1.0, 10.0, 100.0])
    floor = abs(sensitivity) * args.floor * DEG_H
    print(f"predicted flicker floor |S|·σ_f = {floor:.4g} °/h (the generator's σ(τ)/σ_f at τ = 1, 10, 100 s: "
          f"{', '.join(f'{v:.3f}' for v in flicker_adev(1.0, taus))}); bias instability {floor / 0.664:.4g} °/h")
    rate, cfg, wall = rate_means(args.seconds, 10_000, **seed, **{"readout.delay_flicker": args.floor})
    print(f"run: {args.seconds:g} s of physical time in {wall:.0f} s ({cfg.steps / wall / 1e6:.2f} M steps/s)")
    result = output_allan(rate, 100.0, cfg)
    lo, hi = result.bias_instability_interval_deg_h
    print(f"Allan: ARW {result.arw_deg_sqrt_h:.3g} °/√h; bias instability {result.bias_instability_deg_h:.4g} °/h "
          f"(68 %: {lo:.4g}–{hi:.4g}), flicker region {result.flicker}; minimum {result.minimum_deg_h:.4g} °/h at "
          f"τ = {result.minimum_tau_s:.3g} s")
    print(f"measured / predicted bias instability: {result.bias_instability_deg_h / (floor / 0.664):.3f}")
    for tau, adev in zip(result.taus_s, result.adev_rad_s, strict=True):
        print(f"  τ = {tau:9.3f} s  σ = {adev * DEG_H:9.4g} °/h")


if __name__ == "__main__":
    main()
