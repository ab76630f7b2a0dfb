"""The study's scenarios on the graph's output, at short horizons, and gyro_reproduce end to end."""

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import lyapunov_along

from gyro_estimator.adaptive import lyapunov, update_estimates
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.model import from_vector
from gyro_sim.graph import run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize

CONFIG = Path(__file__).resolve().parents[1] / "config"


def graph_metrics(scenario: str, **overrides):
    files = [CONFIG / "abc.yaml", CONFIG / "scenarios" / f"{scenario}.yaml"]
    run = run_graph(files, overrides=overrides)
    cfg = LoopConfig.from_files(*files, overrides=overrides)
    return summarize(run.trajectory, cfg), run


@pytest.mark.ros  # its scenarios run through the graph
def test_fig03_fig04_abc_tracks_far_better_than_dull():
    dull, _ = graph_metrics("fig03_dull", horizon=10.0)
    abc, _ = graph_metrics("fig04_abc", horizon=10.0)
    assert max(abc.rms_e1_last_quarter) < 0.1 * min(dull.rms_e1_last_quarter)
    assert min(dull.rms_e1_last_quarter) > 0.05  # the +20 % error is visible without adaptation


@pytest.mark.ros  # its scenarios run through the graph
def test_fig05_estimates_converge_to_the_plant_without_disturbance():
    """The full 40 time units: Ω̂ within 5 % and K̂ within 1 % of the plant's values."""
    m, _ = graph_metrics("fig04_abc")
    assert abs(m.estimates.omega_z.relative_error) < 0.05, m.estimates.omega_z
    assert max(abs(m.estimates.estimate_errors[k]) for k in ("K_xx", "K_xy", "K_yy")) < 0.01


@pytest.mark.ros  # its scenarios run through the graph
def test_fig07_fig08_robust_term_keeps_the_error_small_after_a_step():
    step = {"horizon": 8.0, "disturbance.step_time": 4.0}
    without, _ = graph_metrics("fig07_step", **step)
    robust, _ = graph_metrics("fig08_step_robust", **step)
    assert max(robust.after_step.rms_e1) < 0.5 * max(without.after_step.rms_e1)
    assert max(robust.after_step.max_e1) < 0.5 * max(without.after_step.max_e1)


@pytest.mark.ros  # its scenarios run through the graph
def test_fig09_park_tracks_and_nearly_coincides_with_abc_at_like_for_like_gains():
    """The finding the report states: with λ = c1 and K_v = c2 the laws differ only by −e1."""
    park, run = graph_metrics("fig09_park", horizon=10.0)
    abc, _ = graph_metrics("fig04_abc_noise", horizon=10.0)
    assert run.exit_codes.keys() >= {"plant_node", "controller_node", "estimator_node"}
    assert max(park.rms_e1_last_quarter) < 1e-2
    np.testing.assert_allclose(park.overshoot, abc.overshoot, rtol=0.1)
    np.testing.assert_allclose(park.rms_e1_last_quarter, abc.rms_e1_last_quarter, rtol=0.1)


def test_park_lyapunov_derivative_is_non_positive_without_disturbance():
    """V̇ = −sᵀK_v s ≤ 0 in continuous time.

    With the hold, same tolerance as the ABC test: V sampled every 0.01 never rises at
    h = 1e-4, one-step rises < 5e-4 V(0), O(h²).
    """
    rises = {}
    for dt in (1e-4, 5e-5):
        cfg = LoopConfig.from_files(CONFIG / "abc.yaml", CONFIG / "scenarios" / "fig09_park.yaml",
                                    overrides={"dt": dt, "horizon": 1.0, "disturbance.noise_std": 0.0})
        v = lyapunov_along(cfg, with_e1=False)
        rises[dt] = np.diff(v).max()
        if dt == 1e-4:
            assert np.diff(v[:: round(0.01 / dt)]).max() <= 0.0
            assert rises[dt] <= 5e-4 * v[0]
            assert v[-1] < 0.2 * v[0]
    assert rises[1e-4] >= 3.5 * rises[5e-5], rises


def test_park_lyapunov_derivative_matches_minus_s_kv_s_pointwise():
    """Continuous-time check of V̇ = −sᵀK_v s with the exact plant derivative (random states)."""
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"law": "park"})
    gains = AdaptationGains(7.0, 3.0, 5.0)
    plant, rng = cfg.plant, np.random.default_rng(5)
    for _ in range(50):
        q, dq = rng.standard_normal((2, 2))
        t = rng.uniform(0, 10)
        est = from_vector(np.array([*cfg.nominal.damping.ravel()[[0, 1, 3]], *cfg.nominal.stiffness.ravel()[[0, 1, 3]],
                                    rng.normal(0, 0.02)]))
        h = 1e-6  # V̇ by a central difference of the continuous flow of (x, θ)

        def flow(s, t=t):
            q_, dq_, th = s
            err = tracking_errors(q_, dq_, cfg.reference.at(t), cfg.control_gains.c1)
            u = cfg.law.compute(q_, dq_, err, th, cfg.control_gains)
            ddq = u - (plant.damping + 2 * plant.rate_matrix) @ dq_ - plant.stiffness @ q_
            return ddq, err

        def v_at(dt_, q=q, dq=dq, est=est, t=t):
            ddq, err = flow((q, dq, est))
            q2, dq2 = q + dt_ * dq, dq + dt_ * ddq
            th2 = update_estimates(est, q, dq, err.e2, gains, dt_)
            e = tracking_errors(q2, dq2, cfg.reference.at(t + dt_), cfg.control_gains.c1)
            return lyapunov(np.zeros(2), e.e2, th2, plant, gains)

        vdot = (v_at(h) - v_at(-h)) / (2 * h)
        _, err = flow((q, dq, est))
        expected = -err.e2 @ cfg.control_gains.c2 @ err.e2
        assert vdot == pytest.approx(expected, rel=1e-4, abs=1e-6)


@pytest.mark.ros
def test_gyro_reproduce_writes_figures_and_report(tmp_path, mplcleanup):
    from gyro_sim.tools.reproduce import main

    assert main(["--out", str(tmp_path), "--horizon", "2.0", "--seeds", "2", "--members", "3", "--workers", "1",
                 "--loop-members", "2"]) == 0
    for n in range(3, 12):
        assert (tmp_path / f"fig{n:02d}.png").stat().st_size > 20_000
    assert (tmp_path / "ls_noise_estimates.png").stat().st_size > 20_000
    report = (tmp_path / "report.md").read_text()
    verdicts = [report.count(f"**{v}**") for v in ("holds", "does not hold", "not assessed")]
    # 7 single-run claims, 3 per estimator on the seeds, 2 per law and estimator on the robustness members;
    # the step at t = 20 lies beyond this horizon (not assessed), and a run shorter than the paper's 40
    # refutes nothing: what does not hold yet is "not decided (horizon T = 2 < 40, the paper's)"
    assert sum(verdicts) == 7 + 2 * 3 + 2 * 4 and verdicts[1] == 0 and verdicts[2] >= 1 + 2 * 2 + 2 * 4
    assert "not decided (horizon T = 2 < 40, the paper's)" in report
    seeds_part = report.split("## The paper's loop against the industry's")[0]
    assert "## The rate estimate on 2 seeds" in report and seeds_part.count("| least_squares |") == 3
    assert "## Robustness on 24 members" in report and "(not decided: the horizon ends before the step)" in report
    assert len((tmp_path / "robustness" / "members.csv").read_text().splitlines()) == 1 + 24
    assert "(1σ; bound " in report
    # the comparison of the loops: its own 150 ms horizon, the installed datasheet, the verdicts
    assert "## The paper's loop against the industry's" in report and "| FTR |" in report
    assert "- rate error over the ±20 % devices (p95 of the relative error): **" in report
    assert "| angle random walk [°/√h] (68 % interval) |" in report
    efficiency = re.search(r"- efficiency \(thermal limit / ARW\): \*\*FTR\*\* \((.*)\)\n", report)
    assert efficiency and len(re.findall(r" [0-9.]+ \([0-9.]+–[0-9.]+\)", efficiency[1])) == 3  # never bare
    assert len((tmp_path / "loops" / "members.csv").read_text().splitlines()) == 1 + 3 * 2
    # and behind a pick-off: the exact state, 1e-14 and 1e-13 m/√Hz, for ABC and FTR (issue 33)
    assert len((tmp_path / "pickoff" / "members.csv").read_text().splitlines()) == 1 + 6 * 2
    assert "| FTR Kalman 1e-13 |" in report and "| ABC Kalman 1e-14 |" in report
    assert "fig09_park" in report and (tmp_path / "bags" / "fig09_park" / "metadata.yaml").is_file()
