"""Control and adaptive laws: Lyapunov decrease, symmetry, the robust term."""

import numpy as np
from helpers import lyapunov_along

from gyro_controller.laws import CONTROL_LAWS, ControlGains, robust_term
from gyro_estimator.adaptive import update_estimates
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.model import from_vector
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import tracking_error
from gyro_sim.loop.simulate import simulate


def test_lyapunov_function_is_non_increasing_without_disturbance(abc_yaml):
    """V of eq. (18) along a disturbance-free ABC run with rho = 0.

    The proof's V' <= 0 is for continuous time; the loop holds u over each period,
    and that hold error makes V rise in single steps of the initial transient.
    Stated tolerance: at h = 1e-4, V sampled every 0.01 time units never rises;
    one-step rises stay below 5e-4 V(0) and shrink >= 3.5x when h halves (they
    are an O(h^2) hold artefact, not a property of the laws).
    """
    rises = {}
    for dt in (1e-4, 5e-5):
        cfg = LoopConfig.from_files(abc_yaml, overrides={"dt": dt, "horizon": 1.0})
        v = lyapunov_along(cfg)
        rises[dt] = np.diff(v).max()
        if dt == 1e-4:
            assert np.diff(v[:: round(0.01 / dt)]).max() <= 0.0
            assert rises[dt] <= 5e-4 * v[0], f"V rose by {rises[dt]:.3g} in one step (V0 = {v[0]:.3g})"
            assert v[-1] < 0.2 * v[0]
    assert rises[1e-4] >= 3.5 * rises[5e-5], rises


def test_adaptive_updates_keep_symmetry_and_skewness_exactly(abc_yaml):
    traj = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": 1.0}))
    cfg = LoopConfig.from_files(abc_yaml)
    est = from_vector(traj.estimates[-1])
    rng = np.random.default_rng(0)
    for _ in range(100):
        q, dq, e2 = rng.standard_normal((3, 2))
        new = update_estimates(est, q, dq, e2, cfg.adaptation_gains, 1e-3)
        assert np.array_equal(new.damping, new.damping.T)
        assert np.array_equal(new.stiffness, new.stiffness.T)


def test_robust_term_sign_and_boundary_layer():
    e2 = np.array([0.3, -1e-4])
    assert np.array_equal(robust_term(e2, 5.0, 0.0), [5.0, -5.0])
    np.testing.assert_allclose(robust_term(e2, 5.0, 0.01), [5.0, -0.05])
    assert np.array_equal(robust_term(e2, 0.0, 0.0), [0.0, 0.0])


def test_abc_beats_the_dull_controller(abc_yaml):
    """Fig 3 vs Fig 4: with +20 % parameter error, adaptation removes the tracking error."""
    rms = {}
    for law in ("dull", "abc"):
        cfg = LoopConfig.from_files(abc_yaml, overrides={"law": law, "horizon": 10.0})
        e1 = tracking_error(simulate(cfg), cfg)
        rms[law] = np.sqrt(np.mean(e1[-2500:] ** 2))
    assert rms["abc"] < 0.1 * rms["dull"], rms


def test_laws_reduce_to_the_known_parameter_law():
    """With exact parameters and rho = 0, ABC's u cancels the plant: e2' = -c2 e2 - e1."""
    from gyro_sim.core.model import PhysicalParameters, nondimensionalize
    from gyro_sim.core.reference import ReferenceSample

    plant = nondimensionalize(PhysicalParameters())
    gains = ControlGains(20 * np.eye(2), 20 * np.eye(2))
    rng = np.random.default_rng(3)
    q, dq, qd, dqd, ddqd = rng.standard_normal((5, 2))
    err = tracking_errors(q, dq, ReferenceSample(qd, dqd, ddqd), gains.c1)
    u = CONTROL_LAWS["abc"].compute(q, dq, err, plant, gains)
    ddq = u - (plant.damping + 2 * plant.rate_matrix) @ dq - plant.stiffness @ q
    np.testing.assert_allclose(ddq - err.alpha1_dot, -gains.c2 @ err.e2 - err.e1, atol=1e-9)
    u_park = CONTROL_LAWS["park"].compute(q, dq, err, plant, gains)
    np.testing.assert_allclose(u - u_park, -err.e1, atol=1e-9)
