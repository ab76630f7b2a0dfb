"""The least-squares rate estimate at short horizons: exact without noise, at the bound with it.

Each test states its claim and tolerance; the 20-seed numbers of the full study are in the
report that `make run` writes.
"""

from pathlib import Path

import numpy as np
import pytest

from gyro_sim.core.model import OMEGA_INDEX, PlantParameters
from gyro_sim.core.plant import rk4_matrices
from gyro_sim.loop.bound import cramer_rao
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config"
LS = {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0]}


DATASHEET = Path(__file__).resolve().parents[1] / "docs" / "datasheet.json"


def run(scenario: str = "fig04_abc", **overrides):
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", CONFIG / "scenarios" / f"{scenario}.yaml",
                                overrides={**LS, **overrides})
    traj = simulate(cfg)
    return cfg, traj, summarize(traj, cfg)


def k_error(m) -> float:
    return max(abs(m.estimates.estimate_errors[n]) for n in ("K_xx", "K_xy", "K_yy"))


def test_without_disturbance_every_estimate_is_exact():
    """T = 5: Ω̂ within 0.01 %, K̂ within 0.01 %, D̂ within 1 % (the gradient law's D̂ is 2,500 % off)."""
    _, traj, m = run(horizon=5.0)
    assert abs(m.estimates.omega_z.relative_error) < 1e-4, m.estimates.omega_z
    assert k_error(m) < 1e-4
    assert max(abs(m.estimates.estimate_errors[n]) for n in ("D_xx", "D_xy", "D_yy")) < 1e-2
    assert np.abs(traj.estimates[-1, 7:]).max() < 1e-6  # no disturbance is found where there is none


def test_tracking_is_at_least_as_good_as_abc_with_the_gradient_law():
    """ABC on the least-squares estimates with the adapted correction: RMS e1 of the last quarter ≤ 1.1 × ABC's."""
    _, _, ls = run(horizon=8.0)
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"horizon": 8.0})
    gradient = summarize(simulate(cfg), cfg)
    assert max(ls.rms_e1_last_quarter) <= 1.1 * max(gradient.rms_e1_last_quarter)


def test_under_noise_the_error_is_at_the_bound_and_the_1sigma_is_honest():
    """T = 10, 8 seeds (std 1 per period): the error is at the bound and the 1σ honest.

    RMS of the final Ω̂ error ≤ 1.6 × the bound (8 seeds give the RMS to ±25 %) and the true
    rate within ±2σ in at least 6 of 8.
    """
    errors, sigmas, bounds = [], [], []
    for seed in range(201, 209):
        _, _, m = run("fig04_abc_noise", horizon=10.0, **{"disturbance.seed": seed})
        w = m.estimates.omega_z
        errors.append(w.error_rad_s)
        sigmas.append(w.stddev_rad_s)
        bounds.append(w.bound_rad_s)
    errors, sigmas = np.array(errors), np.array(sigmas)
    rms, bound = np.sqrt(np.mean(errors**2)), np.mean(bounds)
    assert 0.1 < bound < 3.0  # rad/s: 10 time units of the paper's noise
    assert rms <= 1.6 * bound, (rms, bound)
    assert np.sum(np.abs(errors) <= 2 * sigmas) >= 6, (errors, sigmas)
    np.testing.assert_allclose(sigmas, bounds, rtol=0.2)  # the published 1σ is the bound, not a guess


@pytest.mark.parametrize("scenario", ["fig07_step", "fig08_step_robust"])
def test_a_step_is_one_unknown_more(scenario):
    """Step of 100 at t = 4 (ρ = 0, and ρ = 150 with plain sgn) on noise, 5 seeds.

    RMS of the final Ω̂ error ≤ 1.8 × the bound (the piecewise-constant d̄ is in the bound; 5
    seeds give the RMS to ±35 %), K̂ within 1 % and d̂ within 1 % of the step in every run.
    """
    errors, bounds = [], []
    for seed in range(211, 216):
        _, traj, m = run(scenario, horizon=8.0, **{"disturbance.step_time": 4.0, "disturbance.noise_std": 1.0,
                                                   "disturbance.seed": seed})
        errors.append(m.estimates.omega_z.error_rad_s)
        bounds.append(m.estimates.omega_z.bound_rad_s)
        assert k_error(m) < 0.01
        np.testing.assert_allclose(traj.estimates[-1, 7:], [100.0, 100.0], rtol=0.01)
    assert np.sqrt(np.mean(np.square(errors))) <= 1.8 * np.mean(bounds), (errors, bounds)


@pytest.mark.parametrize("rate,variation", [(-100.0, 0.2), (0.0, 0.2), (100.0, -0.2), (37.0, 0.0)])
def test_no_divergence_over_rates_and_parameter_variations(rate, variation):
    """True rate ±100 rad/s and zero, ±20 % plant: the loop stays bounded and Ω̂ is within 0.01 rad/s."""
    _, traj, m = run(horizon=3.0, **{"physical.omega_z": rate, "variation.spring": variation,
                                     "variation.damping": variation, "variation.coupling": variation})
    assert np.isfinite(traj.state).all() and np.abs(traj.state).max() < 50
    assert abs(m.estimates.omega_z.error_rad_s) < 0.01, m.estimates.omega_z


def test_the_bound_agrees_with_an_independent_fisher_information():
    """The bound from the Hermite regression agrees with an independent Fisher information.

    That of the exact sampled-data model (RK4 propagator, derivatives by central differences), within 2 %.
    """
    cfg, traj, _ = run("fig04_abc_noise", horizon=3.0)
    ours = cramer_rao(traj, cfg).stddev[OMEGA_INDEX]
    x, u = traj.state, traj.control
    theta = np.array([*(traj.estimates[-1][:7]), 0.0, 0.0])

    def force_residual(th):
        """n_k(θ) = Γ⁺ (x_{k+1} − Φ x_k) − u_k − d̄: the held noise force that explains each step."""
        model = PlantParameters(np.array([[th[0], th[1]], [th[1], th[2]]]),
                                np.array([[th[3], th[4]], [th[4], th[5]]]), th[6])
        phi, gamma = rk4_matrices(model, cfg.dt)
        w = (x[1:] - x[:-1] @ phi.T) @ np.linalg.pinv(gamma).T
        return (w - u[:-1] - th[7:]).ravel()

    jac = np.empty((2 * (len(x) - 1), 9))
    for i in range(9):
        step = 1e-6 * max(abs(theta[i]), 1e-3)
        up, down = theta.copy(), theta.copy()
        up[i] += step
        down[i] -= step
        jac[:, i] = (force_residual(up) - force_residual(down)) / (2 * step)
    independent = np.sqrt(np.linalg.inv(jac.T @ jac / cfg.disturbance.noise_std**2)[OMEGA_INDEX, OMEGA_INDEX])
    np.testing.assert_allclose(ours, independent, rtol=0.02)


def test_the_sampled_equations_hold_for_the_true_plant():
    """The equations y = Φ θ hold for the true θ up to RK4's model error (~3e-5, the noise floor), far below |y|."""
    from gyro_estimator.least_squares import regressors
    from gyro_sim.core.model import to_vector

    cfg, traj, _ = run(horizon=0.2)
    phi, y = regressors(np.vstack([traj.state, traj.final_state]), traj.control, cfg.dt)
    residual = y - phi @ np.array(to_vector(cfg.plant))
    assert np.abs(residual).max() < 1e-4 < 1e-2 * np.abs(y).max()


def test_a_sine_rate_inside_the_bandwidth_is_what_the_datasheet_says():
    """10 ± 5 rad/s at 8 Hz through least squares' rate output, against gyro_characterize's Bode point.

    docs/datasheet.json is gyro_characterize's output (the README's datasheet is printed from it): its
    −3 dB frequency lies near 1/(2π·10 ms) = 15.9 Hz, the output's memory, and this run is its 8 Hz
    experiment (same configuration, same code), so the amplitude ratio and phase agree to rounding.
    """
    import json

    from gyro_sim.core.signals import sine_response

    sheet = next(s for s in json.loads(DATASHEET.read_text()) if s["method"] == "least_squares")
    bode = dict(zip(sheet["bode"]["frequency_hz"], zip(sheet["bode"]["amplitude_ratio"], sheet["bode"]["phase_deg"],
                                                      strict=True), strict=True))
    assert 12.0 < sheet["bandwidth"]["f3db_hz"] < 20.0
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", overrides={**LS, "horizon": 312.5, "rate.profile": "sine",
                                                                 "rate.amplitude": 5.0, "rate.frequency": 8.0})
    traj = simulate(cfg)
    omega0 = cfg.physical.omega0
    t, tail = traj.time / omega0, 6 * cfg.steps // 10
    ratio, phase = sine_response(t[tail:], cfg.rate.at(traj.time)[tail:] * omega0,
                                 traj.rate_output[tail:, 0] * omega0, 8.0)
    assert 1 / np.sqrt(2) < ratio < 1.0 and -90.0 < phase < 0.0
    assert (ratio, phase) == pytest.approx(bode[8.0], rel=1e-9)


def test_the_readme_datasheet_is_gyro_characterize_output():
    """The table in the README is the one gyro_characterize printed for docs/datasheet.json."""
    import json

    from gyro_sim.tools.characterize import datasheet_table

    table = datasheet_table(json.loads(DATASHEET.read_text()))
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text().splitlines()
    start = readme.index(table[0])
    assert readme[start:start + len(table)] == table


@pytest.mark.slow
def test_forgetting_keeps_the_noise_variance_and_a_calibrated_1sigma():
    """λ < 1 discounts the degrees of freedom with the sums: σ̂² ≈ 1 (std-1 noise), no false jumps of d̄.

    100 seeds, 20 time units, λ = 0.9999 (a memory of 10,000 periods, two of them in the run): the RMS
    of the final Ω̂ error equals the mean published 1σ within 15 % (100 seeds: ±7 %), and
    no jump of d̄ is declared at λ = 0.999.
    """
    from gyro_estimator.least_squares import residual_variance
    from gyro_sim.loop.members import Members
    from gyro_sim.loop.schema import SCHEMA

    def configs(forgetting, seeds, horizon):
        return [LoopConfig.from_values(SCHEMA.resolve(list({
            **LS, "horizon": horizon, "estimator.forgetting": forgetting, "disturbance.noise_std": 1.0,
            "disturbance.seed": seed}.items()))) for seed in seeds]

    for forgetting in (0.999, 0.9999):
        members = Members(configs(forgetting, [3], 40.0))
        members.run()
        ls = members.ls
        variance = residual_variance(ls.info[0], ls.rhs[0], members.theta[0], ls.scalars[0], ls.settings)
        assert variance == pytest.approx(1.0, abs=0.05), forgetting
        assert ls.jumps == [[]]
    members = Members(configs(0.9999, range(100), 20.0))
    members.run(record=True)
    assert members.recording is not None
    error = members.recording.estimates[:, -1, OMEGA_INDEX] - members.cfgs[0].plant.omega_z
    sigma = members.recording.stddev[:, -1, OMEGA_INDEX]
    assert np.sqrt(np.mean(error**2)) / sigma.mean() == pytest.approx(1.0, abs=0.15)


def test_the_readme_preset_datasheets_are_gyro_characterize_output():
    """The presets' table in the README is ``preset_table`` of docs/datasheet_presets.json (one row each)."""
    import json

    from gyro_sim.tools.characterize import preset_table

    root = Path(__file__).resolve().parents[1]
    sheets = json.loads((root / "docs" / "datasheet_presets.json").read_text())
    assert sorted(sheets) == sorted(p.stem for p in (root / "config" / "gyros").glob("*.yaml"))
    table = preset_table(sheets)
    readme = (root / "README.md").read_text().splitlines()
    start = readme.index(table[0])
    assert readme[start:start + len(table)] == table


@pytest.mark.parametrize("horizon", [0.999, 5.5, 20.999])
def test_the_rank_2_updates_equal_the_exact_solution_of_the_sums(horizon):
    """θ̂ and P of the recursive updates equal (M + wΛ)⁻¹ (r + wΛθ̂_0) solved anew by numpy (LU).

    At 998 and 499 updates since the last re-solve (every ``RESOLVE_PERIODS``) and before the prior is dropped
    (paper_300k: 300 K, correction on): θ̂ within 1e-8 of its unit-noise 1σ √P_ii (measured ≤ 5e-11), P within
    1e-10 of √(P_ii P_jj) (measured ≤ 3e-12).
    """
    from gyro_sim.loop.members import Members

    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml",
                                overrides={"horizon": horizon})
    members = Members([cfg])
    members.run()
    ls = members.ls
    exact, covariance = ls.solved(0)
    unit = np.sqrt(np.diag(covariance))
    assert np.max(np.abs(members.theta[0] - exact) / unit) < 1e-8
    assert np.max(np.abs(ls.covariance[0] - covariance) / np.outer(unit, unit)) < 1e-10
    assert np.array_equal(ls.covariance[0], ls.covariance[0].T)  # kept exactly symmetric


def test_a_recording_computes_the_rate_output_only_where_asked():
    """``output_every``: least squares' rate output at the steps (k + 1) % N == 0 only, NaN between (0: none).

    There the same bits as computed every step; every other recorded array the same.
    """
    from gyro_sim.loop.members import Members

    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml", overrides={"horizon": 3.0})
    every, sampled = Members([cfg]), Members([cfg])
    every.run(record=True)
    sampled.run(record=True, output_every=cfg.imu_periods)
    assert every.recording is not None and sampled.recording is not None
    due = (np.arange(cfg.steps) + 1) % cfg.imu_periods == 0
    assert due.sum() == 3
    assert np.array_equal(sampled.recording.output[0, due], every.recording.output[0, due])
    assert np.isnan(sampled.recording.output[0, ~due]).all()
    for kept, full in zip(sampled.recording.arrays[:4], every.recording.arrays[:4], strict=True):
        assert np.array_equal(kept, full)
    none = Members([cfg])  # 0: no output (nor its sums)
    none.run(record=True, output_every=0)
    assert none.recording is not None and np.isnan(none.recording.output).all()
    for kept, full in zip(none.recording.arrays[:4], every.recording.arrays[:4], strict=True):
        assert np.array_equal(kept, full)
    with pytest.raises(ValueError, match="output_every"):
        Members([cfg]).run(record=True, output_every=-1)


def test_the_estimators_bandwidth_is_what_docs_estimator_md_says():
    """λ = 0.999, T = 10 ms: 'imu' −3 dB at 15.8 Hz, Ω̂ on 'estimates' at 94.3 Hz (docs/estimator.md's table).

    Issue 34: the −3 dB of λ = 0.999 (then 103.9 Hz) was in the CHANGELOG only, and λ = 0.9999 was called
    "~20,000 periods" where its time constant is 1/(1 − λ) = 10,000. Measured by bench/estimator_bandwidth.py's
    own ``responses`` (the pure loop, a 5 rad/s sine): the ratio at 16 Hz is 1/√2 within 5 %, Ω̂'s is above
    1/√2 at 64 Hz and below at 128 Hz.
    """
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("estimator_bandwidth", root / "bench" / "estimator_bandwidth.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    (imu_ratio, _), _ = bench.responses(0.999, 10.0, 16.0)
    assert imu_ratio == pytest.approx(1 / np.sqrt(2), rel=0.05)
    _, (low, _) = bench.responses(0.999, 10.0, 64.0)
    _, (high, _) = bench.responses(0.999, 10.0, 128.0)
    assert low > 1 / np.sqrt(2) > high, (low, high)
    text = (root / "docs" / "estimator.md").read_text()
    assert "| 0.999 | 10 | 15.8 | 9.74 | 94.3 | 1.51 |" in text and "its time constant is 1/(1 − λ)\n  periods" in text
