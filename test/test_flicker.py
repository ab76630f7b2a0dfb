"""The front end's flicker (``readout.delay_flicker``): a 1/f wander of y's delay, the rate's bias instability."""

from pathlib import Path

import numpy as np
import pytest

from gyro_sim.core.drift import DRIFT_PERIODS
from gyro_sim.core.flicker import FlickerStream, flicker_adev
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members

ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
BEHIND = {"noise.temperature": 300.0, "estimator.method": "kalman", "readout.position_noise": 1e-14}


def allan_deviation(y: np.ndarray, sample_time: float, m: int) -> float:
    """The overlapping Allan deviation of the samples ``y`` at τ = m·sample_time (from the phase, IEEE 1139)."""
    x = np.concatenate([[0.0], np.cumsum(y)]) * sample_time
    d = x[2 * m:] - 2.0 * x[m:-m] + x[: -2 * m]
    return float(np.sqrt(np.mean(d**2) / (2.0 * (m * sample_time) ** 2)))


def test_the_flicker_is_one_sequence_whatever_the_blocks():
    """Blocks of any length give the same bits, held for DRIFT_PERIODS periods each (as the drift's)."""
    whole, parts = np.empty(10_000), np.empty(10_000)
    FlickerStream(1e-11, 1e-3, 7).block_into(0, 10_000, whole)
    stream = FlickerStream(1e-11, 1e-3, 7)
    for k0, k1 in [(0, 1), (1, 999), (999, 1000), (1000, 1001), (1001, 4096), (4096, 10_000)]:
        stream.block_into(k0, k1, parts[k0:k1])
    assert np.array_equal(whole, parts)
    held = whole.reshape(-1, DRIFT_PERIODS)
    assert (held == held[:, :1]).all() and len(np.unique(held[:, 0])) == 10
    with pytest.raises(ValueError, match="not the next block"):
        stream.block_into(0, 10, parts[:10])


def test_the_flickers_allan_deviation_is_its_floor():
    """2,000 s of 1 ms samples: the overlapping Allan deviation equals ``flicker_adev`` and sits on the floor.

    Tolerance 10 %: 1σ of an Allan deviation is ~1/√(2·EDF), EDF ≥ ~150 at τ ≤ 4 s over 2,000 s (≤ 6 %; the
    seed is fixed). ``flicker_adev`` is within 1.3 % of the floor from 0.3 s to 1,000 s.
    """
    floor, dt = 1.0, 1e-3
    y = FlickerStream(floor, dt, 2024).samples(2_000_000)
    taus = np.array([0.5, 1.0, 2.0, 4.0])
    measured = np.array([allan_deviation(y, dt, round(t / dt)) for t in taus])
    exact = flicker_adev(floor, taus)
    assert np.allclose(measured, exact, rtol=0.10), measured / exact
    assert np.allclose(flicker_adev(floor, np.geomspace(0.3, 1000.0, 30)), floor, rtol=0.013)


def test_the_rates_wander_is_the_delays_through_the_loops_sensitivity():
    """The flicker moves Ω̂ by the order of S·δτ, S the loop's response to a static ``readout.delay_mismatch``.

    Three runs of 3 s behind a 1e-14 m/√Hz pick-off at 300 K with one seed: the thermal and readout draws are the
    same, so their differences hold the delay's effect alone. S from a static 100 ps is READOUT.md's −K_xy·Δ/4
    (−4,389 °/h per ns; test_electronics: −4,407). The flicker's (floor 100 ps) effect has an Allan deviation at
    τ = 0.1 s of 0.71 × |S|·σ_δτ(τ) (asserted 0.5–0.9), not 1: a change of the mismatch first moves Ω̂ by ~−0.7 S
    (opposite to the static bias), as the filter's static D̂, K̂ have not followed it; they do over a time of the
    order of the run's age (bench/flicker.py: a step at 2 s and at 20 s, the same curve in t/t_step). Over
    1,000 s the bias instability reads 0.84 of |S|·σ_f/0.664 (bench/flicker.py).
    """
    def omega_means(**overrides):
        cfg = LoopConfig.from_files(ABC, overrides={**BEHIND, "horizon": 3000.0, **overrides})
        chunks = []
        Members([cfg]).run(chunk=65_536, mean_every=10_000, on_chunk=lambda _, s: chunks.append(s.copy()))
        return np.concatenate(chunks, axis=1)[0, :, 0] * cfg.physical.omega0

    base = omega_means()
    static = omega_means(**{"readout.delay_mismatch": 1e-10})
    wander = omega_means(**{"readout.delay_flicker": 1e-10})
    sensitivity = float(np.mean(static[50:] - base[50:])) / 1e-10  # rad/s per s
    assert sensitivity * 1e-9 * 3600 * 180 / np.pi == pytest.approx(-4389.0, rel=0.02)
    ratio = allan_deviation((wander - base)[50:], 0.01, 10) / (abs(sensitivity) * flicker_adev(1e-10, [0.1])[0])
    assert 0.5 < ratio < 0.9, ratio
