"""Bad messages, values and bags: rejected, counted, or one line and exit 2; never integrated."""


import subprocess
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from helpers import (
    CONTROL_CODEC,
    ESTIMATES_CODEC,
    HARNESS_RUN,
    STATE_CODEC,
    finish,
    start_node,
)
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gyro_controller.controller_node import ControllerNode
from gyro_estimator.estimator_node import EstimatorNode
from gyro_sim.bag.reader import load_run
from gyro_sim.graph import GraphError, run_graph
from gyro_sim.plant_node import PlantNode
from gyro_sim.ros.topics import CONTROL, ESTIMATES, STATE

pytestmark = pytest.mark.ros  # every test here starts DDS participants


def test_the_recorder_survives_messages_it_cannot_store(harness, tmp_path):
    """A state with a negative stamp is counted as unstorable; the recorder keeps recording and closes its bag."""
    from gyro_sim.bag.reader import open_bag
    from gyro_sim.bag.recorder_node import RecorderNode

    bag = tmp_path / "bag"
    h = harness((RecorderNode, {"recorder.path": str(bag)}))
    rec = h.nodes[0]
    state = h.publisher(JointState, STATE)
    h.spin(5.0, until=state.get_subscription_count)
    state.publish(STATE_CODEC.encode(-5_000_000, [0.0, 0.0, 0.0, 0.0]))  # t = -5 ms
    state.publish(STATE_CODEC.encode(0, [0.1, 0.2, 0.3, 0.4]))
    h.spin(5.0, until=lambda: rec.unstorable.get(STATE, 0) >= 1 and rec.recorded[STATE] >= 1)
    assert rec.unstorable == {STATE: 1} and rec.recorded[STATE] == 1 and not rec.finished.done()
    rec.close()
    with open_bag(bag) as reader:
        stamps = [t for c, t, _ in reader.messages() if c.topic == "/" + STATE]
    assert stamps == [0]


@pytest.mark.parametrize("case", ["exists", "under a file"])
def test_a_bag_path_that_cannot_be_created_exits_2_before_any_step(abc_yaml, prefix, tmp_path, case):
    path = tmp_path / "old" if case == "exists" else tmp_path / "file.txt" / "sub" / "bag"
    if case == "exists":
        path.mkdir()
    else:
        (tmp_path / "file.txt").write_text("")
    [(code, err)] = finish([start_node(prefix, "recorder_node", [abc_yaml],
                                       ros_args=("-p", f"recorder.path:={path}"))], timeout=20)
    why = "exists; allowed: a path that does not exist yet" if case == "exists" else "file.txt' is not a directory"
    assert code == 2 and why in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_bad_run_id_is_refused_at_start():
    from gyro_sim.core.parameters import ParameterError

    context = Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(ParameterError, match=r"lockstep.run_id' = 'a b'; allowed: 1 to 32 letters"):
            ControllerNode(context=context, parameter_overrides=[Parameter("lockstep.run_id", value="a b")])
    finally:
        rclpy.try_shutdown(context=context)


def test_controller_rejects_bad_messages_and_does_not_advance(harness, abc_yaml):
    h = harness((ControllerNode, {}))
    ctl = h.nodes[0]
    state, est = h.publisher(JointState, STATE), h.publisher(JointState, ESTIMATES)
    h.listen(WrenchStamped, CONTROL)
    h.spin(1.0, until=lambda: state.get_subscription_count() and est.get_subscription_count())
    dt = ctl.cfg.dt_ns
    good_theta = ESTIMATES_CODEC.encode(0, [0.01, 0.002, 0.01, 355.3, 71.0, 532.9, 0.0, 0.0, 0.0] + [-1.0] * 9)
    bad = [
        (state, STATE_CODEC.encode(0, [np.nan, 0.0, 0.0, 0.0]), "'state': non-finite values"),
        (state, STATE_CODEC.encode(0, [np.inf, 0.0, 0.0, 0.0]), "'state': non-finite values"),
        (state, JointStateCodecWrongNames().encode(0, [0.0] * 4), "'state': wrong layout"),
        (state, STATE_CODEC.encode(5 * dt, [0.0] * 4), "'state': future stamp"),
        (state, STATE_CODEC.encode(dt // 2, [0.0] * 4), "'state': stamp off the run's grid"),
        (est, ESTIMATES_CODEC.encode(0, [0.0] * 6 + [np.nan] + [0.0] * 11), "'estimates': non-finite values"),
        (est, STATE_CODEC.encode(0, [0.0] * 4), "'estimates': wrong layout"),
    ]
    for pub, raw, _ in bad:
        pub.publish(raw)
    h.spin(1.0, until=lambda: sum(ctl.rejected.values()) >= len(bad))
    assert ctl.rejected == {"'state': non-finite values": 2, "'state': wrong layout": 1, "'state': future stamp": 1,
                            "'state': stamp off the run's grid": 1, "'estimates': non-finite values": 1,
                            "'estimates': wrong layout": 1}
    assert h.received[CONTROL] == []  # nothing advanced
    state.publish(STATE_CODEC.encode(0, [0.0] * 4))
    est.publish(good_theta)
    h.spin(2.0, until=lambda: h.received[CONTROL])
    assert len(h.received[CONTROL]) == 1 and CONTROL_CODEC.decode(h.received[CONTROL][0])[0] == 0
    state.publish(STATE_CODEC.encode(0, [0.0] * 4))  # step 0 again: stale now
    h.spin(1.0, until=lambda: "'state': stale stamp" in ctl.rejected)
    assert ctl.rejected["'state': stale stamp"] == 1 and len(h.received[CONTROL]) == 1


class JointStateCodecWrongNames:
    """A state message with other joint names."""

    def encode(self, stamp, values):
        from gyro_sim.ros.cdr import JointStateCodec

        return JointStateCodec(("a", "b"), frame_id=HARNESS_RUN).encode(stamp, values)


def test_estimator_rejects_bad_state(harness):
    h = harness((EstimatorNode, {}))
    est = h.nodes[0]
    state = h.publisher(JointState, STATE)
    h.listen(JointState, ESTIMATES)
    h.spin(1.0, until=lambda: state.get_subscription_count())
    state.publish(STATE_CODEC.encode(0, [0.0, np.nan, 0.0, 0.0]))
    state.publish(STATE_CODEC.encode(3 * est.cfg.dt_ns, [0.0] * 4))
    h.spin(1.0, until=lambda: sum(est.rejected.values()) >= 2)
    assert est.rejected == {"'state': non-finite values": 1, "'state': future stamp": 1}
    assert h.received[ESTIMATES] == []
    state.publish(STATE_CODEC.encode(0, [0.0] * 4))
    h.spin(2.0, until=lambda: len(h.received[ESTIMATES]) >= 2)
    assert [ESTIMATES_CODEC.decode(r)[0] for r in h.received[ESTIMATES]] == [0, est.cfg.dt_ns]


@pytest.mark.parametrize("control,kind", [
    (lambda k: CONTROL_CODEC.encode(k, [np.nan, 0.0]), "non-finite values"),
    (lambda k: CONTROL_CODEC.encode(k + 7_000_000, [0.0, 0.0]), "future stamp"),
    (lambda k: STATE_CODEC.encode(k, [0.0] * 4), "wrong layout"),
])
def test_plant_stops_on_a_rejected_control(harness, control, kind):
    h = harness((PlantNode, {"lockstep.subscribers": 1}))
    plant = h.nodes[0]
    ctl = h.publisher(WrenchStamped, CONTROL)
    h.listen(JointState, STATE)
    h.spin(3.0, until=lambda: h.received[STATE])
    assert len(h.received[STATE]) == 1
    ctl.publish(control(0))
    h.spin(2.0, until=lambda: plant.finished.done())
    assert plant.finished.result() == 1
    assert plant.rejected == {f"'control': {kind}": 1}
    assert len(h.received[STATE]) == 1  # it did not integrate


def test_divergence_stops_the_run_and_keeps_the_bag(abc_yaml, tmp_path):
    bag = tmp_path / "bag"
    with pytest.raises(GraphError, match="plant_node"):
        run_graph([abc_yaml], overrides={"horizon": 2.0, "safety.max_state": 1.5}, bag=bag)
    run = load_run(bag)
    assert 0 < len(run.trajectory.time) < run.cfg.steps
    assert np.sqrt((run.trajectory.state[-1] ** 2).sum()) <= 1.5
    with pytest.raises(GraphError, match="estimator_node"):
        run_graph([abc_yaml], overrides={"horizon": 2.0, "safety.max_estimate": 500.0})  # K0_yy = 532.9


@pytest.mark.parametrize("bound,node", [("safety.max_state: 1.5", "plant_node"),
                                        ("safety.max_estimate: 500.0", "estimator_node")])
def test_the_compiled_loop_stops_where_the_graph_stops(abc_yaml, tmp_path, capfd, bound, node):
    """gyro_simulate on a diverging run: exit 1 with the graph's line, step and values (issue 36).

    It printed NaN metrics (or, for a bound, metrics past it) and exited 0 where the graph stops with exit 1.
    """
    import re

    from gyro_sim.tools.simulate import main as gyro_simulate

    name, value = bound.split(": ")
    with pytest.raises(GraphError, match=node) as failed:
        run_graph([abc_yaml], overrides={"horizon": 2.0, name: float(value)})
    graph_line = re.search(rf"{node}: (the \w+ diverged at step \d+: .*)\)$", str(failed.value)).group(1)
    overlay = tmp_path / "bound.yaml"
    overlay.write_text(f"/**:\n  ros__parameters:\n    horizon: 2.0\n    {bound}\n")
    capfd.readouterr()
    assert gyro_simulate([str(abc_yaml), str(overlay), "--quiet"]) == 1
    out, err = capfd.readouterr()  # (capsys: the EventsExecutor needs sys.stdout's file descriptor)
    assert err == f"gyro_simulate: error: {graph_line}\n" and "e1" not in out, (err, graph_line)


def test_a_bound_without_a_square_in_a_double_is_a_bound(abc_yaml):
    """safety.max_state = 1e300 (allowed: > 0) ran into OverflowError in the plant (max_state ** 2)."""
    run = run_graph([abc_yaml], overrides={"horizon": 0.05, "safety.max_state": 1e300})
    assert set(run.exit_codes.values()) == {0} and len(run.trajectory.time) == 50


def _analyze(path) -> tuple[int, str]:
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("gyro_loop")) / "lib" / "gyro_loop" / "gyro_analyze"
    proc = subprocess.run([str(exe), str(path)], capture_output=True, text=True, timeout=60)
    return proc.returncode, proc.stderr


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory):
    abc = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
    bag = tmp_path_factory.mktemp("good") / "bag"
    run_graph([abc], overrides={"horizon": 1.0}, bag=bag)
    return bag


FIRST_CHUNK_CUT = 16 * 1024
"""Bytes kept of a truncated bag: less than its first chunk. The recorder closes a chunk every 0.25 s of wall time
(after >= 256 messages, ~45 KB): half the file held one complete chunk in 1 of 5 bags of this 1 s run, which
gyro_analyze then recovers and analyses (exit 0), as it should."""


def _one_error_line(code, err):
    assert code == 2, err  # bad input: the exit-code convention of every executable
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("gyro_analyze: error:"), err
    return lines[0]


def test_analysis_rejects_bad_input(good_bag, tmp_path):
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    assert "no such bag" in _one_error_line(*_analyze(tmp_path / "missing"))
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "x.txt").write_text("hello")
    assert "not a rosbag2 bag" in _one_error_line(*_analyze(tmp_path / "notabag"))
    other = tmp_path / "other"
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=get_typestore(Stores.ROS2_JAZZY))
        w.write(conn, 1, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00")
    line = _one_error_line(*_analyze(other))
    assert "'run_parameters'" in line and "'state'" in line and "/chatter" in line
    for name, damage in (("truncated", "truncate"), ("corrupt", "corrupt")):
        bad = tmp_path / name
        shutil.copytree(good_bag, bad)
        [mcap] = bad.glob("*.mcap")
        data = bytearray(mcap.read_bytes())
        if damage == "truncate":  # inside the first chunk: nothing to recover (test_hostile_input recovers a cut)
            data = data[:FIRST_CHUNK_CUT]
        else:
            data[len(data) // 3 : len(data) // 3 + 4096] = b"\xff" * 4096
        mcap.write_bytes(bytes(data))
        code, err = _analyze(bad)
        if damage == "corrupt":  # the chunk's CRC-32 finds it: the bytes are not those written (exit 1)
            assert code == 1 and err.strip() == f"gyro_analyze: error: {bad}: ALTERED: an mcap chunk's bytes fail " \
                "the CRC-32 its recorder wrote", err
            continue
        line = _one_error_line(code, err)
        assert str(bad) in line


@pytest.mark.parametrize("program", ["plant_node", "gyro_run"])
def test_an_alias_bomb_stops_a_node_and_gyro_run_at_once(abc_yaml, prefix, tmp_path, program):
    """The 449-byte alias bomb as a params file: 1.7 GB in 25 s, then a KeyboardInterrupt traceback at Ctrl-C.

    Now one line and exit 2 before any DDS participant (test_hostile_input.py builds the same file).
    """
    import time

    from test_hostile_input import alias_bomb

    bomb = alias_bomb(tmp_path / "bomb.yaml")
    start = time.monotonic()
    if program == "plant_node":
        [(code, err)] = finish([start_node(prefix, "plant_node", [abc_yaml, bomb])], timeout=30)
    else:
        proc = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_run"), str(abc_yaml), str(bomb)],
                              capture_output=True, text=True, timeout=30)
        code, err = proc.returncode, proc.stderr
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "a YAML alias (*a): aliases are not read" in lines[0], err
    assert time.monotonic() - start < 15.0
