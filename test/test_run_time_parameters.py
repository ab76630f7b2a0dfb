"""Parameters over the parameter service: validated as a whole, applied at a step, recorded and analysed."""


import subprocess
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from helpers import (
    CONTROL_CODEC,
    ESTIMATES_CODEC,
    STATE_CODEC,
    finish,
    fresh_domain,
    long_run,
    start_node,
    start_probe,
    wait_until_recording,
)
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gyro_controller.controller_node import ControllerNode
from gyro_sim.bag.reader import load_run
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.runtime import close_all
from gyro_sim.ros.topics import CONTROL, ESTIMATES, STATE

pytestmark = pytest.mark.ros  # every test here starts DDS participants


def test_parameters_over_the_service_arrays_and_use_sim_time(harness):
    """A second node's AsyncParameterClient, as `ros2 param set` does: rclpy hands arrays over as array.array."""
    from rclpy.parameter_client import AsyncParameterClient

    h = harness((ControllerNode, {}))
    client = AsyncParameterClient(h.probe, "controller_node")
    assert client.wait_for_services(timeout_sec=10.0)

    def set_one(name, value):
        future = client.set_parameters([Parameter(name, value=value)])
        h.spin(10.0, until=future.done)
        return future.result().results[0]

    assert set_one("gains.c2", [30.0, 0.0, 0.0, 30.0]).successful
    assert list(h.nodes[0].get_parameter("gains.c2").value) == [30.0, 0.0, 0.0, 30.0]
    bad = set_one("gains.c2", [30.0, 1.0, 0.0, 30.0])
    assert not bad.successful and "is not symmetric" in bad.reason, bad.reason
    sim = set_one("use_sim_time", True)
    assert not sim.successful and "use_sim_time cannot change during a run" in sim.reason
    assert h.nodes[0].get_parameter("use_sim_time").value is False


def test_run_time_parameter_changes(harness):
    h = harness((ControllerNode, {}))
    ctl = h.nodes[0]
    state, est = h.publisher(JointState, STATE), h.publisher(JointState, ESTIMATES)
    h.listen(WrenchStamped, CONTROL)
    h.spin(1.0, until=lambda: state.get_subscription_count() and est.get_subscription_count())
    theta = [0.01, 0.002, 0.01, 355.3, 71.0, 532.9, 0.0, 0.0, 0.0]
    x = [0.2, -0.1, 0.5, 0.3]
    dt = ctl.cfg.dt_ns

    def step(k):
        state.publish(STATE_CODEC.encode(k * dt, x))
        est.publish(ESTIMATES_CODEC.encode(k * dt, theta + [-1.0] * 9))
        h.spin(2.0, until=lambda: len(h.received[CONTROL]) > k)
        return np.array(CONTROL_CODEC.decode(h.received[CONTROL][k])[1][:2])

    u0 = step(0)
    ok = ctl.set_parameters([Parameter("robust.rho", value=3.0)])[0]
    assert ok.successful
    out_of_range = ctl.set_parameters([Parameter("robust.rho", value=-1.0)])[0]
    assert not out_of_range.successful and "robust.rho" in out_of_range.reason and "range" in out_of_range.reason
    not_symmetric = ctl.set_parameters([Parameter("gains.c2", value=[20.0, 1.0, 0.0, 20.0])])[0]
    assert not not_symmetric.successful and "'gains.c2'" in not_symmetric.reason and "symmetric" in not_symmetric.reason
    read_only = ctl.set_parameters([Parameter("dt", value=0.002)])[0]
    assert not read_only.successful
    assert ctl.get_parameter("robust.rho").value == 3.0 and ctl.get_parameter("dt").value == 0.001
    assert list(ctl.get_parameter("gains.c2").value) == [20.0, 0.0, 0.0, 20.0]
    u1 = step(1)
    from gyro_sim.core.model import from_vector
    from gyro_sim.core.reference import ReferenceTable

    cfg = ctl.cfg
    q, dq = np.array(x[:2]), np.array(x[2:])
    for k, u, rho in ((0, u0, 0.0), (1, u1, 3.0)):
        err = tracking_errors(q, dq, ReferenceTable(cfg.reference, cfg.dt).at_step(k), cfg.control_gains.c1)
        gains = type(cfg.control_gains)(cfg.control_gains.c1, cfg.control_gains.c2, rho, 0.0)
        assert np.array_equal(u, cfg.law.compute(q, dq, err, from_vector(theta), gains)), k


def test_a_change_valid_alone_but_not_with_the_others_is_refused(harness):
    """A change that passes its own check but not the node's other values is refused, the old value kept.

    correction.gamma on a law without estimates (dull) was accepted, and crashed the next step.
    """
    h = harness((ControllerNode, {"law": "dull"}))
    ctl = h.nodes[0]
    refused = ctl.set_parameters([Parameter("correction.gamma", value=[1.0, 1.0, 1.0])])[0]
    assert not refused.successful and "'correction.gamma'" in refused.reason and "dull" in refused.reason
    assert list(ctl.get_parameter("correction.gamma").value) == [0.0, 0.0, 0.0]
    assert ctl.set_parameters([Parameter("robust.rho", value=1.0)])[0].successful  # the others still go through
    assert ctl.apply_pending(0) and ctl.cfg.control_gains.rho == 1.0 and ctl.cfg.correction_gains is None


def test_a_request_is_applied_whole_or_not_at_all(harness):
    """robust.rho with correction.gamma on law dull in one atomic request: refused as a whole, rho kept at 0.

    Checked with what is pending: rho accepted alone, a later gamma still refused, and rho then applied.
    """
    h = harness((ControllerNode, {"law": "dull"}))
    ctl = h.nodes[0]
    result = ctl.set_parameters_atomically([Parameter("robust.rho", value=2.0),
                                            Parameter("correction.gamma", value=[0.0, 1.0, 0.0])])
    assert not result.successful and "'correction.gamma'" in result.reason, result
    assert ctl.get_parameter("robust.rho").value == 0.0 and not ctl.apply_pending(0)
    assert ctl.set_parameters([Parameter("robust.rho", value=2.0)])[0].successful
    assert not ctl.set_parameters([Parameter("correction.gamma", value=[0.0, 1.0, 0.0])])[0].successful
    assert ctl.apply_pending(1) and ctl.cfg.control_gains.rho == 2.0 and ctl.cfg.correction_gains is None


def test_run_time_changes_are_recorded_with_their_step_and_analysed(abc_yaml, prefix, tmp_path):
    """`ros2 param set … robust.rho 5.0` is in the bag as a parameter change at the step it took effect."""
    from rclpy.parameter_client import AsyncParameterClient

    # 30,000 steps: 8,000 took 2.4 s of four processes at ~3,300 steps/s, and in a full suite the parameter
    # service was not found before the nodes had finished (twice)
    params, bag = long_run(tmp_path, abc_yaml, horizon=30.0)
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()
    context, probe, executor = start_probe("param_probe", domain)
    procs = dict(zip(names, (start_node(prefix, n, params, domain=domain) for n in names), strict=True))
    failure = None
    try:
        client = AsyncParameterClient(probe, "controller_node")
        assert client.wait_for_services(timeout_sec=20.0)
        wait_until_recording(bag, list(procs.values()))  # the loop runs (on a loaded machine: seconds later)
        future = client.set_parameters([Parameter("robust.rho", value=5.0)])
        end = time.monotonic() + 10
        while not future.done() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert future.result().results[0].successful
    except AssertionError as exc:  # with every node's stderr (seen once under load: no steps in 30 s)
        failure = exc
    finally:
        results = dict(zip(names, finish(list(procs.values()), timeout=60), strict=True))
        close_all(executor, [probe], context)
    assert failure is None, (failure, domain, results)
    assert all(code == 0 for code, _ in results.values()), results
    run = load_run(bag)
    assert run.complete and len(run.changes) == 1
    change = run.changes[0]
    k = change["step"]
    assert change["node"] == "/controller_node" and change["changes"] == {"robust.rho": 5.0} and 0 < k < 30_000
    assert f"takes effect at step {k}" in results["controller_node"][1]
    unchanged = simulate(LoopConfig.from_files(*params))
    assert np.array_equal(run.trajectory.control[:k], unchanged.control[:k])
    assert not np.array_equal(run.trajectory.control[k:], unchanged.control[k:])
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and f"step {k} (t = {k * 1e-3:g}): /controller_node: robust.rho = 5.0" in out.stdout
