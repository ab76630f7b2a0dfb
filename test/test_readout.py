"""The pick-off: the ARW limit under thermal and readout noise, against an independent Kalman–Bucy filter."""

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from gyro_sim.core.model import PlantParameters
from gyro_sim.core.plant import state_matrices
from gyro_sim.core.readout import drive_lines, readout_psd
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import drive, readout_arw_limit, thermal_arw_limit
from gyro_sim.loop.config import LoopConfig

CONFIG = Path(__file__).resolve().parents[1] / "config"


def true_plant(name, **overrides):
    return LoopConfig.from_files(CONFIG / f"{name}.yaml", overrides={"noise.temperature": 300.0, **overrides})


def kalman_bucy_limit(cfg, position_noise):
    """N [rad/√s] from the innovations of the stationary Kalman–Bucy filter of the true plant (u known).

    ẋ = A x + B (u + w), y = [I 0] x + v, E[w w'] = S δ, E[v v'] = (r/2) I δ. The filter's estimate of
    the Ω_z-sensitivity s = ∂x̂/∂Ω_z obeys ṡ = (A − L C) s + A_Ω x̄ along the drive x̄; its steady
    sinusoidal response per line gives the Fisher information rate ½ Σ (C S)ᴴ (r/2)⁻¹ (C S).
    The solution of the Riccati equation, not a frequency-domain formula.
    """
    a, b = state_matrices(cfg.plant)
    c = np.hstack([np.eye(2), np.zeros((2, 2))])
    noise = 0.5 * readout_psd(position_noise, cfg.physical)
    # scaled so that the Riccati solver sees entries near 1: x ← x/σ with σ² = r/2
    p = solve_continuous_are(a.T, c.T, b @ cfg.thermal.psd @ b.T / noise, np.eye(2))
    gain = p @ c.T  # L = P Cᵀ R⁻¹ in the scaled coordinates (R = I); A − LC is the same in both
    closed = a - gain @ c
    a_omega = np.zeros((4, 4))
    a_omega[2:, 2:] = -2.0 * np.array([[0.0, -1.0], [1.0, 0.0]])  # ∂A/∂Ω_z: −2J on the velocities
    rate = 0.0
    for omega, q in drive_lines(*drive(cfg)):
        mean = np.concatenate([q, 1j * omega * q])
        sensitivity = np.linalg.solve(1j * omega * np.eye(4) - closed, a_omega @ mean)
        y = c @ sensitivity
        rate += 0.5 * float(np.real(y.conj() @ y)) / noise
    return float(np.sqrt(cfg.physical.omega0 / rate))


@pytest.mark.parametrize("name", ["abc", "ftr"])
def test_the_limit_without_readout_is_the_thermal_limit(name):
    cfg = true_plant(name)
    assert readout_arw_limit(cfg, 0.0) == pytest.approx(thermal_arw_limit(cfg), rel=1e-12)


@pytest.mark.parametrize("name", ["abc", "ftr"])
@pytest.mark.parametrize("position_noise", [1e-15, 1e-14, 1e-13])
def test_the_limit_equals_an_independent_kalman_bucy_filter(name, position_noise):
    """The Whittle form against the Riccati solution within 2 % (measured: equal to 1e-14 relative)."""
    cfg = true_plant(name)
    assert readout_arw_limit(cfg, position_noise) == pytest.approx(kalman_bucy_limit(cfg, position_noise), rel=0.02)


@pytest.mark.parametrize(("name", "overrides", "expected"), [
    ("abc", {}, (0.2209, 0.2460, 1.031, 10.03)),
    ("ftr", {}, (0.0857, 0.0875, 0.1687, 0.7416)),
])
def test_the_limits_of_the_physics_notes(name, overrides, expected):
    """READOUT.md's table (computed independently) to its 4 digits: 0, 1e-15, 1e-14, 1e-13 m/√Hz."""
    cfg = true_plant(name, **overrides)
    got = [readout_arw_limit(cfg, q) * DEG_PER_ROOT_HOUR for q in (0.0, 1e-15, 1e-14, 1e-13)]
    assert got == pytest.approx(expected, rel=6e-4)


def test_matched_modes_pay_off_only_with_the_quadrature_trimmed():
    """FTR with k_yy = k_xx: 0.1118 / 0.7144 °/√h at 1e-14 / 1e-13 with k_xy kept, 0.0857 / 0.0858 trimmed."""
    cfg = true_plant("ftr")
    k = cfg.plant.stiffness.copy()
    k[1, 1] = k[0, 0]
    matched = cfg.__class__(**{**cfg.__dict__, "plant": PlantParameters(cfg.plant.damping, k, cfg.plant.omega_z)})
    k_trimmed = k.copy()
    k_trimmed[0, 1] = k_trimmed[1, 0] = 0.0
    trimmed = cfg.__class__(**{**cfg.__dict__,
                               "plant": PlantParameters(cfg.plant.damping, k_trimmed, cfg.plant.omega_z)})
    got = [readout_arw_limit(c, q) * DEG_PER_ROOT_HOUR for c in (matched, trimmed) for q in (1e-14, 1e-13)]
    assert got == pytest.approx([0.1118, 0.7144, 0.0857, 0.0858], rel=6e-4)
    assert readout_arw_limit(trimmed, 1e-13) == pytest.approx(kalman_bucy_limit(trimmed, 1e-13), rel=0.02)


def test_an_adc_adds_its_quantisation_noise():
    """16 bits over ±2 µm at 1 MS/s: 2.5e-14 m/√Hz (READOUT.md); 20 bits 1.6e-15; and from samples.

    A drive of 1 µm at an irrational multiple of the sample rate, rounded to the LSB: the error's
    variance is Δ²/12 within 2 % (10⁶ samples).
    """
    from gyro_sim.core.readout import quantisation_asd

    assert quantisation_asd(16, 2e-6, 1e6) == pytest.approx(2.49e-14, rel=2e-3)
    assert quantisation_asd(20, 2e-6, 1e6) == pytest.approx(1.56e-15, rel=2e-3)
    lsb = 4e-6 / 2**16
    q = 1e-6 * np.cos(2 * np.pi * (np.sqrt(2.0) / 1000.0) * np.arange(1_000_000))
    error = np.round(q / lsb) * lsb - q
    assert np.var(error) * 2.0 / 1e6 == pytest.approx(quantisation_asd(16, 2e-6, 1e6) ** 2, rel=0.02)
