"""Plant model: conversion from physical values, variations, RK4 propagator, reference."""

import numpy as np
import pytest

from gyro_sim.core.disturbance import DisturbanceSpec, disturbance_sequence
from gyro_sim.core.model import PhysicalParameters, from_vector, nondimensionalize, to_vector, with_variation
from gyro_sim.core.plant import Propagator, state_matrices
from gyro_sim.core.reference import Reference

PAPER_D = np.array([[0.01, 0.002], [0.002, 0.01]])
PAPER_K = np.array([[355.3, 70.99], [70.99, 532.9]])


def test_paper_physical_values_give_paper_matrices():
    plant = nondimensionalize(PhysicalParameters())
    np.testing.assert_allclose(plant.damping, PAPER_D, rtol=1e-12)
    # The paper rounds K to 4 digits; k_xy = 12.776 gives 70.978 (the paper prints 70.99).
    np.testing.assert_allclose(plant.stiffness, PAPER_K, rtol=2e-4)
    assert plant.omega_z == pytest.approx(0.01, rel=1e-12)
    assert nondimensionalize(PhysicalParameters(k_xy=12.779)).stiffness[0, 1] == pytest.approx(70.99, abs=5e-3)


def test_variation_scales_diagonal_and_coupling_separately():
    nominal = nondimensionalize(PhysicalParameters())
    plant = with_variation(nominal, spring=0.2, damping=-0.1, coupling=0.5)
    np.testing.assert_allclose(np.diag(plant.stiffness), 1.2 * np.diag(nominal.stiffness))
    np.testing.assert_allclose(np.diag(plant.damping), 0.9 * np.diag(nominal.damping))
    assert plant.stiffness[0, 1] == plant.stiffness[1, 0] == pytest.approx(1.5 * nominal.stiffness[0, 1])
    assert plant.damping[0, 1] == pytest.approx(1.5 * nominal.damping[0, 1])
    assert plant.omega_z == nominal.omega_z


def test_estimate_vector_round_trip_is_exact():
    p = with_variation(nondimensionalize(PhysicalParameters()), 0.13, 0.07, -0.3)
    q = from_vector(to_vector(p))
    assert np.array_equal(q.damping, p.damping) and np.array_equal(q.stiffness, p.stiffness)
    assert q.omega_z == p.omega_z


def _staged_rk4(a, b, x, w, h):
    f = lambda s: a @ s + b @ w  # noqa: E731
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("substeps", [1, 4])
def test_propagator_equals_staged_rk4(substeps):
    plant = with_variation(nondimensionalize(PhysicalParameters()), 0.2, 0.2, 0.2)
    a, b = state_matrices(plant)
    dt = 1e-3
    prop = Propagator(plant, dt, substeps)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, w = rng.standard_normal(4), 100 * rng.standard_normal(2)
        ref = x
        for _ in range(substeps):
            ref = _staged_rk4(a, b, ref, w, dt / substeps)
        np.testing.assert_allclose(prop.step(x, w), ref, rtol=1e-12, atol=1e-12)


def test_propagator_converges_at_fourth_order():
    """Against the exact solution e^{At} x0: halving h cuts the error by ~2^4."""
    plant = with_variation(nondimensionalize(PhysicalParameters()), 0.2, 0.2, 0.2)
    a, _ = state_matrices(plant)
    lam, v = np.linalg.eig(a)
    x0 = np.array([1.0, -0.5, 0.0, 2.0])
    exact = (v @ np.diag(np.exp(lam * 1.0)) @ np.linalg.solve(v, x0)).real
    errors = []
    for h in (1e-2, 5e-3):
        prop, x = Propagator(plant, h), x0
        for _ in range(round(1.0 / h)):
            x = prop.step(x, np.zeros(2))
        errors.append(np.abs(x - exact).max())
    assert 12.0 < errors[0] / errors[1] < 20.0


def test_reference_derivatives_match_finite_differences():
    ref = Reference(np.array([1.0, 0.5]), np.array([6.17, 5.11]), np.array([0.0, 0.3]))
    t, h = 1.234, 1e-5
    s = ref.at(t)
    np.testing.assert_allclose(s.velocity, (ref.at(t + h).position - ref.at(t - h).position) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(s.acceleration, (ref.at(t + h).velocity - ref.at(t - h).velocity) / (2 * h),
                               rtol=1e-6)
    np.testing.assert_allclose(ref.at(0.0).position, [1.0, 0.5 * np.cos(0.3)])


def test_disturbance_is_seeded_held_and_stepped():
    spec = DisturbanceSpec(noise_std=2.0, sample_steps=5, seed=7, step_amplitude=(100.0, -50.0), step_time=0.02)
    d = disturbance_sequence(spec, 40, 1e-3)
    assert np.array_equal(d, disturbance_sequence(spec, 40, 1e-3))
    noise = d - np.where(np.arange(40)[:, None] >= 20, [100.0, -50.0], 0.0)
    assert np.array_equal(noise[0:5], np.repeat(noise[:1], 5, axis=0))
    assert not np.array_equal(noise[0], noise[5])
    assert not np.array_equal(d, disturbance_sequence(DisturbanceSpec(2.0, 5, 8), 40, 1e-3))
    big = disturbance_sequence(DisturbanceSpec(noise_std=2.0, seed=3), 200_000, 1e-3)
    assert big.std() == pytest.approx(2.0, rel=0.01)


def test_reference_table_matches_the_reference_across_blocks():
    from gyro_sim.core.reference import ReferenceTable

    ref = Reference(np.array([1.0, 0.7]), np.array([6.17, 5.11]), np.array([0.1, -0.2]))
    table = ReferenceTable(ref, 1e-3)
    for k in (0, 1, ReferenceTable.BLOCK - 1, ReferenceTable.BLOCK, 3 * ReferenceTable.BLOCK + 17, 5):
        got, want = table.at_step(k), ref.at(k * 1e-3)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_rate_profiles_in_physical_units():
    """rad/s, rad/s² and Hz of physical time, converted once: Ω ← Ω/ω0, f → 2π f/ω0 per time unit."""
    from gyro_sim.core.rate_profile import RateProfile

    w0 = 1000.0
    t = np.array([0.0, 5.0, 10.0, 20.0])
    step = RateProfile.physical("step", w0, 10.0, 5.0, 10.0, 0.0, 0.0, 0.0, (0.0, 0.0), 40.0)
    np.testing.assert_array_equal(step.at(t) * w0, [10.0, 10.0, 15.0, 15.0])
    ramp = RateProfile.physical("ramp", w0, 10.0, 0.0, 10.0, 1e5, 0.0, 0.0, (0.0, 0.0), 40.0)
    # 1e5 rad/s² for 10 time units = 10 ms of physical time: +1,000 rad/s
    np.testing.assert_allclose(ramp.at(t) * w0, [10.0, 10.0, 10.0, 1010.0])
    sine = RateProfile.physical("sine", w0, 10.0, 5.0, 0.0, 0.0, 50.0, 0.0, (0.0, 0.0), 40.0)
    # 50 Hz has a period of 20 ms = 20 time units
    np.testing.assert_allclose(sine.at(np.array([0.0, 5.0, 10.0, 15.0])) * w0, [10.0, 15.0, 10.0, 5.0], atol=1e-12)
    chirp = RateProfile.physical("chirp", w0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, (10.0, 110.0), 40.0)
    tt = np.linspace(0.0, 40.0, 4001)
    seconds, total = tt / w0, 40.0 / w0  # the same sweep written in physical time: 10 Hz → 110 Hz
    np.testing.assert_allclose(chirp.at(tt) * w0, np.sin(2 * np.pi * (10.0 * seconds + 50.0 * seconds**2 / total)),
                               atol=1e-9)
    assert RateProfile.physical("constant", w0, 10.0, 5.0, 1.0, 1.0, 1.0, 1.0, (1.0, 1.0), 4.0).at(t).tolist() == [
        0.01] * 4
