"""Start-up, as `ros2 run` starts the nodes: in any order, with or without an estimator, stopped early."""

import signal
import time

import numpy as np
import pytest
import rclpy
from helpers import LOOP, finish, fresh_domain, logged_at, start_node, write_yaml
from rclpy.context import Context

from gyro_sim.bag.reader import load_run
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.topics import STOP

pytestmark = pytest.mark.ros  # every test here starts DDS participants


def _wait_for_graph(domain: int, topic: str, publishers: int, subscribers: int, timeout: float = 30.0) -> None:
    """Wait until ``topic`` has that many publishers and subscribers in ``domain`` (seen from a probe)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node("probe", context=context)
        deadline = time.monotonic() + timeout
        while (node.count_publishers(topic) < publishers or node.count_subscribers(topic) < subscribers):
            assert time.monotonic() < deadline, f"'{topic}' never had {publishers} publishers"
            time.sleep(0.05)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_stop_before_a_peer_has_the_run_id_stops_it_at_once(abc_yaml, prefix, tmp_path):
    """A peer that stops while another node still waits for the plant's run id: that node stops too.

    It does not wait its start-up timeout (here 20 s; 30 s by default). The estimator has a run id of its own and no
    plant comes: the controller, which takes the id from a plant, hears only the estimator's stop.
    """
    domain = fresh_domain()
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"lockstep.startup_timeout": 20.0},
                                                         "estimator_node": {"lockstep.run_id": "early"}})]
    controller = start_node(prefix, "controller_node", params, domain=domain)
    estimator = start_node(prefix, "estimator_node", params, domain=domain)
    try:
        _wait_for_graph(domain, f"/{STOP}", 2, 2)
        # The graph lists the endpoints before DDS matches them (0.5 s was short once, beside two suites): a
        # stop sent before the match is lost (stops are volatile), and the node waits its start-up timeout.
        time.sleep(2.0)
        signalled = time.time()
        estimator.send_signal(signal.SIGINT)
        controller.wait(timeout=25)
    finally:
        (c_code, c_err), (e_code, e_err) = finish([controller, estimator])
    assert e_code == 0 and "stopped by signal" in e_err, e_err
    assert c_code == 1 and "peer /estimator_node of run 'early' stopped (stopped by signal) before this node had " \
                           "the run id" in c_err, c_err
    took = logged_at(c_err, "peer /estimator_node of run 'early' stopped") - signalled
    assert took < 2.0, took  # its log line: its exit may wait up to the 5 s exit deadline (Fast-DDS#6513)


def test_a_loop_without_estimator_records_every_step(abc_yaml, prefix, tmp_path):
    """law: dull as three processes (plant, controller, recorder): no estimator, no 'estimates'.

    The recorder reads the law from the controller's run_parameters and counts a step complete without
    'estimates' (else the plant would stall at the recorder window until every node timed out).
    """
    bag = tmp_path / "bag"
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {
        "/**": {"law": "dull", "horizon": 0.5},
        "plant_node": {"lockstep.subscribers": 1},
        "recorder_node": {"recorder.path": str(bag)},
    })]
    domain = fresh_domain()
    procs = [start_node(prefix, n, params, domain=domain) for n in ("recorder_node", "plant_node", "controller_node")]
    results = finish(procs, timeout=60)
    assert [c for c, _ in results] == [0, 0, 0], [e for _, e in results]
    run = load_run(bag)
    assert run.complete and run.counts["state"] == 500 and run.counts["estimates"] == 0
    assert np.array_equal(run.trajectory.state, simulate(LoopConfig.from_files(*params)).state)


def test_a_recorder_that_joins_a_run_under_way_records_from_there_and_says_what_it_missed(abc_yaml, prefix,
                                                                                           tmp_path):
    """The plant started without a recorder (none within ``lockstep.recorder_grace``); one comes later.

    It records from the first message it gets
    on each topic, says from which step, and the bag analyses as partial: the steps it holds equal the
    pure loop's bit for bit.
    """
    from gyro_sim.tools.analyze import analyze

    bag = tmp_path / "bag"
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"horizon": 40.0},
                                                         "plant_node": {"lockstep.recorder_grace": 0.5}})]
    domain = fresh_domain()
    loop = [start_node(prefix, n, params, domain=domain) for n in ("plant_node", "controller_node", "estimator_node")]
    try:
        said = []
        while not any("starting without one" in line for line in said):
            line = loop[0].stderr.readline()
            assert line, "".join(said)
            said.append(line)
        recorder = start_node(prefix, "recorder_node", params, domain=domain, ros_args=["-p", f"recorder.path:={bag}"])
        (code, err), *others = finish([recorder, *loop], timeout=90)
    finally:
        for p in loop:
            p.kill()
    assert [c for c, _ in others] == [0, 0, 0], [e for _, e in others]
    assert code == 0 and "joined the run at step" in err, err
    run = load_run(bag)
    first, n = round(run.trajectory.time[0] / run.cfg.dt), len(run.trajectory.time)
    assert not run.complete and first > 0 and n > 0
    if "lost steps" not in err:
        assert first + n == run.cfg.steps
    core = simulate(LoopConfig.from_files(*params))
    assert np.array_equal(run.trajectory.state, core.state[first : first + n])
    assert np.array_equal(run.trajectory.estimates, core.estimates[first : first + n])
    assert analyze(bag).metrics.first_step == first


def test_four_nodes_with_only_the_params_file_record_every_step(abc_yaml, prefix, tmp_path):
    """The default configuration records every step without -p lockstep.subscribers or recorder_window.

    The recorder is started last, 0.5 s after the others: the plant waits for it (recorder_grace 2 s).
    """
    bag = tmp_path / "bag"
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"horizon": 3.0},
                                                        "recorder_node": {"recorder.path": str(bag)}})]
    domain = fresh_domain()
    procs = [start_node(prefix, n, params, domain=domain) for n in ("plant_node", "controller_node", "estimator_node")]
    time.sleep(0.5)
    procs.append(start_node(prefix, "recorder_node", params, domain=domain))
    results = finish(procs, timeout=60)
    assert all(code == 0 for code, _ in results), results
    assert "a recorder is there" in results[0][1]
    run = load_run(bag)
    assert run.complete and all(run.counts[t] == 3000 for t in LOOP), run.counts
    assert np.array_equal(run.trajectory.state, simulate(LoopConfig.from_files(*params)).state)


@pytest.mark.parametrize("refused", ["recorder_node", "estimator_node"])
def test_a_peer_refused_at_start_stops_the_run(abc_yaml, prefix, tmp_path, refused):
    """A recorder whose bag path exists exited 2, and the plant ran on without a bag after its grace.

    Now the refused node sends the plant's run a stop before it exits 2: the plant, here told to wait 60 s
    for a recorder, and its peers stop within seconds (exit 1), naming the refusal; the plant passes the stop on
    to a peer the refused node had not yet discovered.
    """
    old = tmp_path / "old"
    old.mkdir()
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"plant_node": {"lockstep.recorder_grace": 60.0}})]
    domain = fresh_domain()
    others = [n for n in ("plant_node", "controller_node", "estimator_node") if n != refused]
    loop = [start_node(prefix, n, params, domain=domain) for n in others]
    try:
        _wait_for_graph(domain, "/run_parameters", publishers=len(loop), subscribers=len(loop))
        bad = ["-p", f"recorder.path:={old}"] if refused == "recorder_node" else ["-p", "adaptation.gamma_d:=-1.0"]
        start = time.monotonic()
        node = start_node(prefix, refused, params, domain=domain, ros_args=bad)
        (code, err), *rest = finish([node, *loop], timeout=60)
        took = time.monotonic() - start
    finally:
        for p in loop:
            p.kill()
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith(f"[{refused}] error: "), err
    why = err.strip().split("error: ", 1)[1]
    assert [c for c, _ in rest] == [1] * len(rest), [e[-600:] for _, e in rest]
    plant = rest[0][1]
    assert f"peer /{refused} stopped (refused at start: {why}) before" in plant, plant[-1500:]
    for _, peer in rest[1:]:  # told by the refused node, or by the plant if discovered too late for that
        assert f"/{refused} stopped (refused at start: {why})" in peer, peer[-1500:]
    # Not the plant's 60 s grace, nor the peers' 30 s start-up timeout (once 28 s: only the plant had heard it);
    # 4.5–9.6 s seen, the refused node's start-up and its wait for the plant (up to 5 s) included
    assert took < 20.0, took
