"""The graph equals the pure-numpy loop bit for bit: in one process and across processes."""

import time
from pathlib import Path

import numpy as np
import pytest
from helpers import finish, start_node

from gyro_sim.bag.trajectory import trajectory_from_raw
from gyro_sim.graph import record, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate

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


def test_dull_controller_runs_without_estimator(abc_yaml):
    overrides = dict(SHORT, law="dull")
    run = run_graph([abc_yaml], overrides=overrides)
    assert "estimator_node" not in run.exit_codes
    assert_same(simulate(LoopConfig.from_files(abc_yaml, overrides=overrides)), run.trajectory)


@pytest.mark.parametrize("method", ["gradient", "least_squares", "demodulator"])
def test_three_processes_equal_core_loop(abc_yaml, prefix, tmp_path: Path, method):
    """Each node reads its own block; the demodulator runs with the controller's law ftr."""
    extra = tmp_path / "multi.yaml"
    extra.write_text(
        "/**:\n  ros__parameters:\n    horizon: 1.5\n"
        "plant_node:\n  ros__parameters:\n    lockstep:\n      subscribers: 3\n      recorder_window: 48\n"
        "    disturbance:\n      noise_std: 1.0\n    noise:\n      temperature: 300.0\n"
        "    drift:\n      temperature_std: 1.0\n      time_constant: 0.001\n"
        f"estimator_node:\n  ros__parameters:\n    estimator:\n      method: {method}\n"
        "controller_node:\n  ros__parameters:\n    correction:\n      gamma: "
        f"{[100.0] * 3 if method == 'least_squares' else [0.0] * 3}\n"
        f"    law: {'ftr' if method == 'demodulator' else 'abc'}\n"
    )
    params = [abc_yaml, extra]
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
