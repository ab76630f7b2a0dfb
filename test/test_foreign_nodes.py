"""Other runs, players, strangers and forgers in the domain: ignored, set aside, or the run stops naming them."""


import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from helpers import (
    STATE_CODEC,
    finish,
    fresh_domain,
    start_node,
    start_probe,
    write_yaml,
)
from sensor_msgs.msg import JointState

from gyro_controller.controller_node import ControllerNode
from gyro_sim.bag.reader import BagError, load_run
from gyro_sim.core.parameters import RECORDER_WINDOW
from gyro_sim.graph import GraphError, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.topics import CONTROL, STATE, run_codecs

pytestmark = pytest.mark.ros  # every test here starts DDS participants


def test_a_node_takes_the_plants_run_id_and_handles_what_came_before(harness):
    """An empty ``lockstep.run_id``: the controller takes the plant's, holding what came before.

    It waits for a plant's run_parameters, holds the loop messages that arrive before, then handles
    them in order; another plant's run and messages without the id are ignored and counted.
    """
    from std_msgs.msg import String

    from gyro_sim.ros.topics import PARAMETERS, run_parameters_text

    h = harness((ControllerNode, {"lockstep.run_id": "", "law": "dull"}))
    ctl = h.nodes[0]
    state, params = h.publisher(JointState, STATE), h.probe.create_publisher(String, PARAMETERS, LOOP_QOS)
    h.listen(WrenchStamped, CONTROL)
    h.spin(5.0, until=state.get_subscription_count)
    ours, other = run_codecs("r1"), run_codecs("r2")
    state.publish(STATE_CODEC.encode(0, [0.0] * 4))  # the harness id: not of the run to come
    state.publish(ours.state.encode(0, [0.1, 0.0, 0.0, 0.0]))
    h.spin(0.5)
    assert ctl.run_id is None and h.received[CONTROL] == [] and ctl.guard.held == 2
    params.publish(String(data=run_parameters_text("/plant_node", {}, "plant", "r1")))
    h.spin(5.0, until=lambda: h.received[CONTROL])
    assert ctl.run_id == "r1" and ctl.codecs is ours
    assert [ours.control.decode(r)[0] for r in h.received[CONTROL]] == [0]  # its control carries the run id
    params.publish(String(data=run_parameters_text("/other/plant_node", {}, "plant", "r2")))
    state.publish(other.state.encode(ctl.cfg.dt_ns, [0.0] * 4))
    h.spin(2.0, until=lambda: ctl.guard.foreign.get(STATE, 0) >= 2)
    assert ctl.run_id == "r1" and ctl.guard.foreign == {STATE: 2} and len(h.received[CONTROL]) == 1
    assert ctl.rejected == {}


@pytest.mark.parametrize("domains", ["different", "same"])
def test_two_runs_at_once_do_not_change_each_other(abc_yaml, prefix, tmp_path, domains):
    """Two loops side by side: in two domains, or in one with their own run ids (``lockstep.run_id``).

    In one domain each node uses its run's messages only, names the other plant, and both runs equal the pure
    loop bit for bit. (Two loops in one domain that both leave the run id to the plant are ambiguous:
    a node takes the first plant it hears; give them ids, or domains.)
    """
    runs = []
    domain = fresh_domain()
    for i in range(2):
        bag = tmp_path / f"bag{i}"
        params = [abc_yaml, write_yaml(tmp_path / f"p{i}.yaml", {
            "/**": {"horizon": 1.5, "lockstep.run_id": f"run{i}" if domains == "same" else ""},
            "plant_node": {"lockstep.subscribers": 3, "lockstep.recorder_window": RECORDER_WINDOW,
                           "disturbance.noise_std": 1.0, "disturbance.seed": i},
            "recorder_node": {"recorder.path": str(bag)},
        })]
        procs = [start_node(prefix, n, params, domain=domain)
                 for n in ("recorder_node", "plant_node", "controller_node", "estimator_node")]
        runs.append((params, bag, procs))
        if domains == "different":
            domain = fresh_domain()
    for i, (params, bag, procs) in enumerate(runs):
        results = finish(procs, timeout=60)
        assert [c for c, _ in results] == [0, 0, 0, 0], [e for _, e in results]
        run = load_run(bag)
        assert run.complete and run.counts["state"] == 1500  # no messages of the other run
        assert np.array_equal(run.trajectory.state, simulate(LoopConfig.from_files(*params)).state)
        if domains == "same":
            assert any(f"another run in this domain: plant /plant_node (run 'run{1 - i}')" in e for _, e in results)


def _intruder(mode: str) -> subprocess.Popen[str]:
    import sys

    intruder = subprocess.Popen([sys.executable, str(Path(__file__).parent / "intruder.py"), mode],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # On a loaded machine its start-up (imports, rclpy) can outlast a short run: wait until it is there.
    assert intruder.stdout is not None and intruder.stdout.readline().strip() == "up", intruder.communicate()
    return intruder


def _stopped_beside(mode: str, match: str, abc_yaml: Path, tmp_path: Path):
    """A 100-unit run in one process beside ``intruder.py MODE``: it must stop (``match``); (error, its bag)."""
    intruder = _intruder(mode)
    try:
        with pytest.raises(GraphError, match=match) as caught:
            run_graph([abc_yaml], overrides={"horizon": 100.0}, bag=tmp_path / "bag")
    finally:
        intruder.kill()
        intruder.communicate()
    return str(caught.value), load_run(tmp_path / "bag")


@pytest.mark.parametrize("topic", ["state", "recorder/progress", "control"])
def test_a_foreign_publisher_on_a_loop_topic_is_ignored_named_and_set_aside(abc_yaml, prefix, tmp_path, topic, capfd):
    """A foreign node on a loop topic changes nothing: the run equals the undisturbed one bit for bit.

    The messages carry the run id, the foreign ones (another frame id) are ignored and counted, the second
    publisher is
    named at once, the recorder files them under '<topic>/set_aside' and gyro_analyze says how many it
    left out; readers keep all, so the flood (~10,000 messages a second) evicts nothing.
    """
    # Alone, the in-process loop runs 1,500 steps in < 0.1 s on a quiet machine (~19,000 steps/s): faster than the
    # intruder's first flood reaches it. 4,000 give it time to; under the flood the loop slows to a few hundred
    # steps/s (it reads every foreign control). The other intruders send every 10 ms: a run of a few seconds.
    # On a fast host (the suite in 558 s) 4,000 steps once ended before the flood reached the plant: the run is then
    # repeated once, as the check below needs the intruder there; each run must equal the undisturbed one.
    steps = 4_000 if topic == "control" else 8_000
    consumer = {"state": "controller_node", "recorder/progress": "plant_node", "control": "plant_node"}[topic]
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": steps * 1e-3}))
    intruder = _intruder(topic)
    try:
        for runs in (1, 2):  # noqa: B007 (the assertion below names how many it took)
            shutil.rmtree(tmp_path / "bag", ignore_errors=True)
            run = run_graph([abc_yaml], overrides={"horizon": steps * 1e-3}, bag=tmp_path / "bag")
            assert np.array_equal(run.trajectory.state, core.state)
            assert np.array_equal(run.trajectory.control, core.control)
            assert np.array_equal(run.trajectory.estimates, core.estimates)
            if run.ignored.get(consumer, {}).get(topic, 0) >= 1:
                break
    finally:
        intruder.kill()
        intruder.communicate()
    assert run.ignored[consumer][topic] >= 1, (runs, run.ignored)  # the intruder was there during the run
    err = capfd.readouterr().err
    assert f"a second publisher on '/{topic}': " in err and "/intruder" in err, err[-3000:]
    bag = load_run(tmp_path / "bag")
    assert bag.complete and bag.counts["state"] == bag.counts["control"] == bag.counts["/clock"] == steps
    if topic != "recorder/progress":  # the recorder subscribes to 'state' and 'control', not to its own progress
        assert bag.set_aside.get(topic, 0) >= 1, bag.counts
        out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(tmp_path / "bag")],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert f"set aside, not analysed: {bag.set_aside[topic]} on '{topic}'" in out.stdout, out.stdout


def test_a_node_that_copies_the_run_id_stops_the_run_naming_it(abc_yaml, prefix, tmp_path):
    """A forger (the run id copied from the wire, stamps from /clock) stops the run; what ran is the undisturbed.

    Only DDS security keeps such a node out (docs/ros.md, 'Foreign nodes'); without it, its messages fit the
    layout, and the first one that does not fit the lockstep (a stamp already taken) stops the run while
    the topic has a second publisher. A forged message taken before the peer's own could change at most
    the steps after it until the peer's arrives (one or two), so the bag is compared up to those. The
    forger may be caught at its first message (seen: stopped at step 1), so the run may be that short.
    """
    error, run = _stopped_beside("forger", r"a second publisher on '/state': .*/intruder", abc_yaml, tmp_path)
    assert "/plant_node" in error  # both publishers named
    done = len(run.trajectory.time)
    assert 0 < done < 100_000
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": done * 1e-3}))
    kept = max(done - 2, 0)
    assert np.array_equal(run.trajectory.state[:kept], core.state[:kept])
    assert np.array_equal(run.trajectory.control[:kept], core.control[:kept])


def test_a_node_that_forges_the_recorders_progress_stops_the_run_naming_it(abc_yaml, prefix, tmp_path):
    """Plausible progress with the run id copied, ahead of the recorder: the plant stops at the first misfit.

    The real recorder's next progress repeats a step the forger confirmed: the plant rejects it while the topic
    has two publishers, and stops the run naming both. Every step in the bag is the undisturbed run's.
    """
    error, run = _stopped_beside("progress-forger", r"a second publisher on '/recorder/progress': .*/intruder",
                                 abc_yaml, tmp_path)
    assert "/recorder_node" in error  # both publishers named
    done = len(run.trajectory.time)
    assert 0 < done < 100_000 and not run.set_aside  # nothing of the run's own was filed apart
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": done * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state) and np.array_equal(run.trajectory.control, core.control)


def test_a_document_of_a_node_that_does_not_take_part_is_set_aside(abc_yaml, prefix, tmp_path):
    """A 'run_parameters' with the run id copied, naming a controller /park_node (law park) that sends no control.

    The recorder stores a document only once the node it names publishes its group's topic; this one is
    set aside after 2 s, and the bag analyses as the ABC run it was.
    """
    intruder = _intruder("documents")
    try:
        run_graph([abc_yaml], overrides={"horizon": 8.0}, bag=tmp_path / "bag")
    finally:
        intruder.kill()
        _, said = intruder.communicate()
    run = load_run(tmp_path / "bag")
    assert run.complete and run.cfg.law.name == "abc" and "/park_node" not in run.parameters
    assert run.set_aside.get("run_parameters") == 1, (run.counts, said)


def test_a_forged_change_in_a_nodes_name_stops_the_run_naming_the_publishers(abc_yaml, prefix, tmp_path):
    """A 'parameter_changes' with the run id copied, in the controller's name: rho = 0 at step 100.

    The node a document names knows what it sent: the controller stops the run, naming the topic's
    publishers, and the bag says so (gyro_analyze: "STOPPED before the end by /controller_node: …").
    """
    _, run = _stopped_beside("change-forger", r"'parameter_changes' document of run '\w+' names this node, which "
                             r"did not send it \(publishers of '/parameter_changes': .*/intruder", abc_yaml, tmp_path)
    # The change may be in the bag (the recorder cannot tell), but so is the stop.
    assert [s["node"] for s in run.stops] == ["/controller_node"] and "did not send it" in run.stops[0]["why"]
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(tmp_path / "bag")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "STOPPED before the end by /controller_node: failed: a 'parameter_changes' " \
                                   "document" in out.stdout, out.stdout


def test_a_second_recorder_of_the_run_stops_it_naming_both(abc_yaml, prefix, tmp_path):
    """A second recorder_node in the domain takes the run id like any peer and confirms steps too.

    Its progress repeats the other's steps, and its run_parameters are a second recorder's:
    the run stops, naming both recorders.
    """
    other = start_node(prefix, "recorder_node", [abc_yaml], ros_args=["-r", "__node:=other_recorder"])
    context, probe, _ = start_probe("probe", int(os.environ["ROS_DOMAIN_ID"]))
    try:
        deadline = time.monotonic() + 30.0  # it is up and named in the graph (a loaded machine takes seconds)
        while "/other_recorder" not in [f"/{i.node_name}" for i in probe.get_publishers_info_by_topic(
                "/recorder/progress")]:
            assert time.monotonic() < deadline and other.poll() is None, finish([other])
            time.sleep(0.1)
        with pytest.raises(GraphError) as caught:
            run_graph([abc_yaml], overrides={"horizon": 100.0}, bag=tmp_path / "bag")
    finally:
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        other.send_signal(signal.SIGINT)
        finish([other])
    # Whichever sees it first: the plant (two progress sequences) or a recorder (two recorders' documents).
    # Naming is best effort: under a second suite's load the in-process graph listed neither the other's node
    # nor its matched writer 3 s after its message had arrived (seen 2 in ~12 runs).
    error = str(caught.value)
    assert "a second publisher on '/recorder/progress'" in error or "two 'run_parameters' documents" in error, error
    assert "/recorder_node" in error, error
    try:
        run = load_run(tmp_path / "bag")
    except BagError as exc:  # stopped at step 0: the bag has no whole step
        assert "the bag has no messages on" in str(exc)
        return
    done = len(run.trajectory.time)
    assert done < 100_000
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": max(done, 1) * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state[:done])
