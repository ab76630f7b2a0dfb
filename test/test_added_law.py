"""A law added through its registry entry alone runs everywhere, bit for bit: the README's "Adding a controller".

The toy law is a PID law on the estimated model with the integral of e1 as its own state; it is added
with ``law_added`` (what ``CONTROL_LAWS`` holds for a shipped law) and run by ``gyro_simulate``'s main,
the batch and the in-process graph.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gyro_controller.laws import CONTROL_LAWS, ControlLaw, LawConfig
from gyro_sim.bag.reader import load_run
from gyro_sim.core.compiled import fma, inline_kernel
from gyro_sim.core.parameters import ParameterError, ParameterSpec, as_float
from gyro_sim.core.reference import reference_table
from gyro_sim.loop.batch import simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.loop.schema import SCHEMA, add_law, law_added
from gyro_sim.loop.simulate import simulate
from gyro_sim.tools import simulate as simulate_tool


@inline_kernel
def pid_step(x, err, theta, integral, gains, dt):
    """The force (D̂ + 2Ω̂) q̇ + K̂ q + α̇1 − k_p e1 − k_d e2 − k_i ∫e1 dt; the state is ∫e1 dt (two entries)."""
    w = theta[6]
    cx = fma(theta[0], x[2], (theta[1] - 2.0 * w) * x[3]) + fma(theta[3], x[0], theta[4] * x[1])
    cy = fma(theta[1] + 2.0 * w, x[2], theta[2] * x[3]) + fma(theta[4], x[0], theta[5] * x[1])
    kp, kd, ki = gains[0], gains[1], gains[2]
    ux = cx + err[6] - kp * err[0] - kd * err[4] - ki * integral[0]
    uy = cy + err[7] - kp * err[1] - kd * err[5] - ki * integral[1]
    return ux, uy, (integral[0] + err[0] * dt, integral[1] + err[1] * dt)


def pid_gains(cfg: LawConfig) -> np.ndarray:
    return np.array([as_float(cfg.values[f"pid.{name}"]) for name in ("kp", "kd", "ki")])


PID = ControlLaw(
    name="pid", adaptive=True, code=100, step=pid_step, state_size=2,
    initial_state=lambda cfg: np.zeros(2), gains=pid_gains,
    parameters=tuple(ParameterSpec(f"pid.{name}", "controller", value, f"law pid: {name} (non-dimensional)",
                                   minimum=0.0) for name, value in (("kp", 1.0), ("kd", 20.0), ("ki", 0.5))))
OVERRIDES = {"law": "pid", "horizon": 1.5, "disturbance.noise_std": 1.0, "pid.ki": 2.0}


def test_the_law_exists_only_while_added(abc_yaml):
    with law_added(PID):
        assert "pid" in SCHEMA.specs["law"].choices and "pid.ki" in SCHEMA.specs
        assert LoopConfig.from_files(abc_yaml, overrides=OVERRIDES).law is PID
    assert "pid" not in CONTROL_LAWS and "pid" not in SCHEMA.specs["law"].choices and "pid.ki" not in SCHEMA.specs
    with pytest.raises(ParameterError, match="pid"):
        LoopConfig.from_files(abc_yaml, overrides=OVERRIDES)


@pytest.mark.parametrize("value", [".nan", "1.0e300", "-1.0", ".inf", "2"])
def test_an_added_laws_parameters_are_checked_as_every_other(abc_yaml, tmp_path: Path, capsys, value):
    """A bad value of the law's own parameter: gyro_simulate says so in one line and exits 2 before any step.

    NaN, inf, a negative, an int, and 1.0e300, which YAML 1.1 (rcl's and ours) reads as a string: without the
    exponent's sign it is no double.
    """
    params = tmp_path / "bad.yaml"
    params.write_text(f"/**:\n  ros__parameters:\n    law: pid\n    horizon: 0.01\n    pid:\n      ki: {value}\n")
    with law_added(PID):
        code = simulate_tool.main([str(abc_yaml), str(params), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("gyro_simulate: error: ") and "pid.ki" in err, err
    assert len(err.strip().splitlines()) == 1, err


def test_a_law_or_parameter_name_is_taken_once():
    """add_law refuses a name in use, and a law whose parameter another spec has; nothing is left half-added."""
    with law_added(PID), pytest.raises(ValueError, match="exists already"):
        add_law(PID)
    clash = dataclasses.replace(PID, name="pid2", parameters=(*PID.parameters[:1], SCHEMA.specs["robust.rho"]))
    with pytest.raises(ValueError, match=r"declared twice: \['robust.rho'\]"):
        add_law(clash)
    assert "pid2" not in CONTROL_LAWS and "pid.kp" not in SCHEMA.specs


def test_an_added_law_runs_in_the_loop_the_batch_and_gyro_simulate(abc_yaml, tmp_path: Path, capsys):
    with law_added(PID):
        cfg = LoopConfig.from_files(abc_yaml, overrides=OVERRIDES)
        core = simulate(cfg)
        # it tracks (the reference has amplitude 1), and its state is its own: ∫e1 dt moved
        ref = cfg.reference
        desired = reference_table(ref.amplitude, ref.frequency, ref.phase, core.time[-500:])[:, :2]
        assert np.sqrt(np.mean((core.state[-500:, :2] - desired) ** 2)) < 0.05
        members = Members([cfg])
        members.run()
        assert members.law.state.shape == (1, 2) and np.abs(members.law.state).max() > 1e-6
        # the batch: member 0 is the single run, bit for bit, beside a member with other gains
        other = LoopConfig.from_files(abc_yaml, overrides=OVERRIDES | {"pid.kd": 30.0})
        batch = simulate_batch([cfg, other], record=True)
        assert batch.trajectories is not None
        first, second = batch.trajectories
        assert np.array_equal(first.state, core.state) and np.array_equal(first.control, core.control)
        assert np.array_equal(first.estimates, core.estimates)
        assert not np.array_equal(second.control, core.control)
        # gyro_simulate's main writes the bag the graph would record: the same run
        bag = tmp_path / "pid"
        assert simulate_tool.main([str(abc_yaml), *_overlay(tmp_path), "--horizon", "1.5", "--bag", str(bag),
                                   "--quiet"]) == 0
        assert "(pid, gradient estimator)" in capsys.readouterr().out
        run = load_run(bag)
        assert run.cfg.law is PID
        assert np.array_equal(run.trajectory.state, core.state)
        assert np.array_equal(run.trajectory.control, core.control)


def _overlay(tmp_path: Path) -> list[str]:
    """The overrides as a parameter file (gyro_simulate reads files)."""
    path = tmp_path / "pid.yaml"
    path.write_text("/**:\n  ros__parameters:\n    law: pid\n    disturbance:\n      noise_std: 1.0\n"
                    "    pid:\n      ki: 2.0\n")
    return [str(path)]


@pytest.mark.ros
def test_an_added_law_runs_in_the_graph_bit_for_bit(abc_yaml):
    from gyro_sim.graph import run_graph

    with law_added(PID):
        core = simulate(LoopConfig.from_files(abc_yaml, overrides=OVERRIDES))
        run = run_graph([abc_yaml], overrides=OVERRIDES)
    assert set(run.exit_codes.values()) == {0}
    assert np.array_equal(run.trajectory.state, core.state)
    assert np.array_equal(run.trajectory.control, core.control)
    assert np.array_equal(run.trajectory.estimates, core.estimates)
