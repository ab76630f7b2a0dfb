"""The batch core: every member equals its single run bit for bit; metrics as summarize's; divergence."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIG

from gyro_sim.loop.batch import METRICS, simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate

BASE = CONFIG / "abc.yaml"
LS = CONFIG / "scenarios" / "ls_noise.yaml"


def members(count: int, files=(BASE,), **common):
    """Members that differ in everything a member may differ in: plant, rate, noise seed, step, gains."""
    out = []
    for i in range(count):
        o = {"horizon": 2.0, "disturbance.noise_std": 1.0, "disturbance.seed": 11 * i + 3,
             "variation.k_xx": 0.07 * i - 0.1, "variation.d_xy": -0.05 * i, "physical.omega_z": 10.0 + 3.0 * i,
             "gains.c2": [20.0 + i, 1.0, 1.0, 25.0 - i], "robust.rho": 0.3 * (i % 2),
             "robust.boundary_layer": 0.05 * (i % 3 == 0), "adaptation.gamma_omega": 80.0 + 10.0 * i,
             "initial.position": [0.1 * i, 0.0], "disturbance.step_amplitude": [0.4 * i, -0.2 * i],
             "disturbance.step_time": 1.0} | common
        out.append(LoopConfig.from_files(*files, overrides=o))
    return out


def assert_bit_identical(cfgs):
    result = simulate_batch(cfgs, record=True)
    assert result.trajectories is not None
    for i, (cfg, member) in enumerate(zip(cfgs, result.trajectories, strict=True)):
        single = simulate(cfg)
        assert np.array_equal(single.state, member.state), i
        assert np.array_equal(single.control, member.control), i
        assert np.array_equal(single.final_state, member.final_state), i
        if single.estimates is not None:
            assert np.array_equal(single.estimates, member.estimates), i
    return result


@pytest.mark.parametrize("law", ["abc", "park", "dull"])
def test_members_equal_single_runs_bit_for_bit(law):
    assert_bit_identical(members(5, law=law))


@pytest.mark.parametrize("overrides", [{"rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": 10.0},
                                       {"substeps": 3}], ids=["sine-rate", "substeps"])
def test_members_with_a_time_varying_rate_or_substeps_equal_single_runs(overrides):
    assert_bit_identical(members(4, **overrides))


def test_least_squares_members_with_jumps_equal_single_runs():
    """Least squares is a batch of one for a single gyro; its jumps of d̄ are kept per member."""
    from gyro_estimator.least_squares import LeastSquaresEstimator
    from gyro_sim.loop.members import Members

    cfgs = members(4, files=(BASE, LS), **{"estimator.prior_time": 0.5, "disturbance.step_time": 1.2})
    cfgs = [LoopConfig.from_values(c.values | {"disturbance.step_amplitude": [40.0 * i, 0.0]})
            for i, c in enumerate(cfgs)]
    trajs = assert_bit_identical(cfgs).trajectories
    assert trajs is not None
    batch = Members(cfgs)
    batch.run()
    for i, (cfg, traj) in enumerate(zip(cfgs, trajs, strict=True)):
        single = LeastSquaresEstimator(cfg.initial_estimate, cfg.dt, cfg.least_squares)
        for k in range(cfg.steps):  # the estimator node's calls, fed the recorded run
            single.update(traj.state[k, :2], traj.state[k, 2:], None, None if k == 0 else traj.control[k - 1])
            if k + 1 < cfg.steps:
                assert np.array_equal(single.theta, traj.estimates[k + 1]), (i, k)
                assert np.array_equal(single.stddev(), traj.estimate_stddev[k + 1]), (i, k)
        assert batch.ls.jumps[i] == single.jumps, i
    assert batch.ls.jumps[0] == [] and all(len(j) == 1 for j in batch.ls.jumps[1:]), batch.ls.jumps


def test_metrics_equal_summarize_of_the_single_run():
    """Running sums against summarize's whole-array definitions: equal to 1e-12 (summation order differs)."""
    cfgs = members(3)
    result = simulate_batch(cfgs)
    assert set(result.metrics) == set(METRICS)
    for i, cfg in enumerate(cfgs):
        m = summarize(simulate(cfg), cfg)
        got = result.metrics
        for axis, name in enumerate("xy"):
            assert got[f"rms_e1_{name}"][i] == pytest.approx(m.rms_e1[axis], rel=1e-12)
            assert got[f"rms_e1_last_quarter_{name}"][i] == pytest.approx(m.rms_e1_last_quarter[axis], rel=1e-12)
            assert got[f"max_e1_{name}"][i] == m.max_e1[axis]
            assert got[f"peak_u_{name}"][i] == m.peak_u[axis]
            assert got[f"settling_time_{name}"][i] == pytest.approx(m.settling_time[axis], rel=1e-15, nan_ok=True)
        assert got["omega_error_rel"][i] == pytest.approx(m.estimates.omega_z.relative_error, rel=1e-12)
        assert got["omega_estimate_rad_s"][i] == pytest.approx(m.estimates.omega_z.estimate_rad_s, rel=1e-15)
        k_errors = [abs(m.estimates.estimate_errors[n]) for n in ("K_xx", "K_xy", "K_yy")]
        assert got["k_error_max_rel"][i] == pytest.approx(max(k_errors), rel=1e-12)
        assert got["diverged"][i] == 0.0


def test_a_diverging_member_is_flagged_and_the_others_go_on():
    """γ = 1e4 makes the explicit-Euler adaptation unstable at h = 1e-3; its neighbours are untouched."""
    cfgs = members(3)
    bad = LoopConfig.from_files(BASE, overrides={"horizon": 2.0, "adaptation.gamma_d": 1e4, "adaptation.gamma_k": 1e4})
    result = simulate_batch([cfgs[0], bad, cfgs[1], cfgs[2]], record=True)
    m = result.metrics
    assert list(m["diverged"]) == [0.0, 1.0, 0.0, 0.0]
    assert 0.0 < m["diverged_at"][1] < 0.1 and np.isnan(m["rms_e1_x"][1]) and np.isnan(m["omega_error_rel"][1])
    assert result.trajectories is not None
    for j, cfg in zip((0, 2, 3), cfgs, strict=True):
        assert np.array_equal(simulate(cfg).state, result.trajectories[j].state)


def test_a_batch_refuses_members_that_cannot_share_a_step():
    with pytest.raises(ValueError, match="a batch shares"):
        simulate_batch([members(1)[0], members(1, law="park")[0]])
