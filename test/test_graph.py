"""The graph equals the pure-numpy loop bit for bit: in one process and across processes."""

import time
from pathlib import Path

import numpy as np
import pytest
from helpers import finish, start_node

from gyro_estimator.kalman import DELAY_X, DELAY_Y, HALF_CODES, LSB, VARIANCE
from gyro_sim.bag.reader import read_raw
from gyro_sim.bag.trajectory import trajectory_from_raw
from gyro_sim.graph import record, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.kalman import pick_off_settings
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.cdr import frame_id
from gyro_sim.ros.topics import MEASURED, OBSERVED, STATE, run_codecs
from gyro_sim.tools.analyze import analyze

pytestmark = pytest.mark.ros  # every test here starts DDS participants

SHORT = {"horizon": 1.5}  # 1,500 steps


def assert_same(a, b):
    assert a.state.shape == b.state.shape
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.control, b.control)
    if a.estimates is None:
        assert b.estimates is None
    else:
        assert np.array_equal(a.estimates, b.estimates)


LEAST_SQUARES = {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0],
                 "disturbance.step_amplitude": [50.0, -30.0], "disturbance.step_time": 1.2,
                 "rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": 200.0, "noise.temperature": 3e5,
                 "drift.temperature_std": 1.0, "drift.time_constant": 1e-3}


@pytest.mark.parametrize("executor,estimator", [("events", {}), ("single", {}), ("events", LEAST_SQUARES)],
                         ids=["events", "single", "least_squares"])
def test_one_process_graph_equals_core_loop(abc_yaml, executor, estimator):
    overrides = dict(SHORT, **{"disturbance.noise_std": 1.0, "robust.rho": 2.0, "robust.boundary_layer": 0.05},
                     **estimator)
    core = simulate(LoopConfig.from_files(abc_yaml, overrides=overrides))
    run = run_graph([abc_yaml], overrides=overrides, executor=executor)
    assert set(run.exit_codes.values()) == {0}
    assert_same(core, run.trajectory)
    assert np.array_equal(core.final_state, run.trajectory.final_state)
    assert np.array_equal(core.estimate_stddev, run.trajectory.estimate_stddev)
    if estimator:  # the least-squares path: a step found, a 1σ published
        assert np.abs(run.trajectory.estimates[-1, 7:] - [50.0, -30.0]).max() < 0.5
        assert (run.trajectory.estimate_stddev[-1] > 0).all()
        true_rate = summarize(run.trajectory, run.cfg).estimates.true_values["Omega_z"] * 1000.0  # the sine at the end
        assert true_rate == pytest.approx(10.0 + 5.0 * np.sin(2 * np.pi * 200.0 * 1.499e-3), rel=1e-12)


CONFIG = Path(__file__).resolve().parents[1] / "config"
ELECTRONICS = {"readout.delay_flicker": 1e-11, "readout.delay_error": 2e-9, "actuator.bits": 18,
               "actuator.noise": 1e-8, "drift.temperature_std": 0.1, "drift.time_constant": 1e-3}
"""Every part of the electronics on at once, beside the commercial front end's noise, ADC, delay and 1 ns mismatch."""


@pytest.mark.parametrize("loop", ["abc", "ftr"])
def test_one_process_graph_behind_a_pick_off_equals_core_loop(abc_yaml, tmp_path: Path, loop):
    """The plant samples y_k, the filter feeds the controller q̂, q̇̂: the compiled loop's bits, and the bag has both."""
    files = [abc_yaml, CONFIG / "gyros" / "commercial_front_end.yaml",
             *([CONFIG / "ftr_pickoff.yaml"] if loop == "ftr" else [])]
    overrides = dict(SHORT, **ELECTRONICS)
    cfg = LoopConfig.from_files(*files, overrides=overrides)
    core = simulate(cfg)
    run = run_graph(files, overrides=overrides, bag=tmp_path / "bag")
    assert set(run.exit_codes.values()) == {0}
    assert_same(core, run.trajectory)
    assert np.array_equal(core.final_state, run.trajectory.final_state)
    assert np.array_equal(core.estimate_stddev, run.trajectory.estimate_stddev)
    assert core.estimate_stddev[-1, 6] > 0  # Ω̂_z's 1σ: the filter's, not NO_STDDEV
    # what the loop saw: y_k on the ADC's grid, the pick-off's noise from the truth; q̂ between them
    raw, _ = read_raw(tmp_path / "bag", [STATE, MEASURED, OBSERVED])
    codecs = run_codecs(frame_id(raw[STATE][0]) or "")
    stamps, measured = codecs.measured.decode_many(raw[MEASURED])
    _, observed = codecs.state.decode_many(raw[OBSERVED])
    assert np.array_equal(stamps, np.arange(cfg.steps) * cfg.dt_ns) and len(observed) == cfg.steps
    settings = pick_off_settings(cfg)
    codes = measured / settings[LSB]
    assert np.array_equal(codes, np.round(codes)) and np.abs(codes).max() < settings[HALF_CODES]
    x = run.trajectory.state
    delayed = x[:, :2] - settings[[DELAY_X, DELAY_Y]] * x[:, 2:]  # q(t_k − τ) to first order: (ωτ)² ~ 1e-7
    noise = np.std(measured - delayed, axis=0)
    assert noise == pytest.approx(np.sqrt(settings[VARIANCE]), rel=0.1)  # its noise and rounding
    assert np.std(observed[:, :2] - x[:, :2], axis=0).max() < 0.5 * noise.min()
    # gyro_analyze says the metrics are the truth's and how far what the loop saw was from it
    view = analyze(tmp_path / "bag").pick_off
    assert view is not None
    assert view.measured_error == pytest.approx(tuple(np.sqrt(np.mean((measured - x[:, :2]) ** 2, axis=0))), rel=1e-12)
    assert view.position_error == pytest.approx(tuple(np.sqrt(np.mean((observed[:, :2] - x[:, :2]) ** 2, axis=0))),
                                                rel=1e-12)


def test_dull_controller_runs_without_estimator(abc_yaml):
    overrides = dict(SHORT, law="dull")
    run = run_graph([abc_yaml], overrides=overrides)
    assert "estimator_node" not in run.exit_codes
    assert_same(simulate(LoopConfig.from_files(abc_yaml, overrides=overrides)), run.trajectory)


@pytest.mark.parametrize("method", ["gradient", "least_squares", "demodulator", "kalman"])
def test_three_processes_equal_core_loop(abc_yaml, prefix, tmp_path: Path, method):
    """Each node reads its own block; the demodulator runs with the controller's law ftr.

    The Kalman filter runs behind the commercial front end and a DAC (in ``/**``), built of the plant's and the
    controller's run_parameters.
    """
    behind = method == "kalman"
    extra = tmp_path / "multi.yaml"
    extra.write_text(
        "/**:\n  ros__parameters:\n    horizon: 1.5\n"
        + ("    actuator:\n      bits: 18\n      noise: 1.0e-8\n" if behind else "")
        # behind a pick-off the plant waits for one reader of its y_k, the filter (the recorder records it too)
        + f"plant_node:\n  ros__parameters:\n    lockstep:\n      subscribers: {2 if behind else 3}\n"
        "      recorder_window: 48\n"
        f"    disturbance:\n      noise_std: {0.0 if behind else 1.0}\n    noise:\n      temperature: 300.0\n"
        "    drift:\n      temperature_std: 1.0\n      time_constant: 0.001\n"
        f"estimator_node:\n  ros__parameters:\n    estimator:\n      method: {method}\n"
        "controller_node:\n  ros__parameters:\n    correction:\n      gamma: "
        f"{[100.0] * 3 if method in ('least_squares', 'kalman') else [0.0] * 3}\n"
        f"    law: {'ftr' if method == 'demodulator' else 'abc'}\n"
    )
    params = [abc_yaml, *([CONFIG / "gyros" / "commercial_front_end.yaml"] if behind else []), extra]
    procs = [start_node(prefix, exe, params) for exe in ("plant_node", "controller_node", "estimator_node")]

    def peers_gone() -> None:  # their participants' removal is handled before ours is deleted (Fast-DDS#6513)
        for p in procs:
            p.wait(timeout=30)
        time.sleep(0.3)

    try:
        recorder = record(params, before_teardown=peers_gone)
    finally:
        results = finish(procs)
    assert [code for code, _ in results] == [0, 0, 0], [err for _, err in results]
    cfg = LoopConfig.from_files(*params)
    assert cfg.steps == 1500
    assert_same(simulate(cfg), trajectory_from_raw(recorder.raw, cfg))
    # behind a pick-off a recorder keeps what the loop saw beside the truth, without being told
    assert [len(recorder.raw.get(t, [])) for t in (MEASURED, OBSERVED)] == ([1500, 1500] if behind else [0, 0])
