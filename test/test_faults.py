"""Faults: dead peers, signals, bad messages, divergence, run-time parameters, bad bags, isolation."""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from helpers import finish, fresh_domain, start_node, wait_until_recording, write_yaml
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gyro_controller.controller_node import ControllerNode
from gyro_estimator.estimator_node import EstimatorNode
from gyro_sim.bag.reader import BagError, load_run
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.graph import GraphError, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.plant_node import PlantNode
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import close_all, make_executor
from gyro_sim.ros.topics import CONTROL, ESTIMATES, STATE, run_codecs

pytestmark = pytest.mark.ros  # every test here starts DDS participants

HARNESS_RUN = "harness"
"""The run id of the nodes under a ``Harness``: the test plays their peers, with this id."""
STATE_CODEC, CONTROL_CODEC, ESTIMATES_CODEC = (run_codecs(HARNESS_RUN).state, run_codecs(HARNESS_RUN).control,
                                               run_codecs(HARNESS_RUN).estimates)

LOOP = ("state", "estimates", "control", "/clock")


NODES = ["recorder_node", "plant_node", "controller_node", "estimator_node"]


def _start_loop(prefix: Path, params: list[Path], domain: int | None = None):
    """The four nodes as processes, like `ros2 run`, in a fresh domain (or ``domain``): (names, {name: proc})."""
    domain = fresh_domain() if domain is None else domain
    return NODES, {n: start_node(prefix, n, params, domain=domain) for n in NODES}


def _probe(name: str, domain: int):
    """A node of the test's own, in a private context on ``domain``, with its executor."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(name, context=context)
    executor = make_executor("events", context)
    executor.add_node(node)
    return context, node, executor


def _long_run(tmp_path: Path, abc: Path, **extra) -> list[Path]:
    bag = tmp_path / "bag"
    return [abc, write_yaml(tmp_path / "p.yaml", {
        # 3 s: a recorder that starts late on a loaded machine can lag its plant by > 1.5 s at the first
        # steps (seen once in a clean-clone CI run: "nothing recorded after 30 s", every node timed out).
        "/**": {"horizon": 1000.0, "lockstep.timeout": 3.0, **extra},
        "plant_node": {"lockstep.subscribers": 3, "lockstep.recorder_window": 48},
        "recorder_node": {"recorder.path": str(bag)},
    })], bag


@pytest.mark.parametrize("victim,topic", [("controller_node", "control"), ("estimator_node", "estimates")])
def test_killed_peer_stops_the_plant_naming_it_and_the_bag_is_kept(abc_yaml, prefix, tmp_path, victim, topic):
    params, bag = _long_run(tmp_path, abc_yaml)
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()  # the killed node's participant lingers ~20 s: keep it away from other tests
    procs = dict(zip(names, (start_node(prefix, n, params, domain=domain) for n in names), strict=True))
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(1.0)
        procs[victim].kill()
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    code, err = results["plant_node"]
    assert code == 1, err
    assert "lockstep timeout" in err and f"/{victim}" in err and f"'{topic}'" in err, err
    assert "Traceback" not in err
    assert results["recorder_node"][0] == 1  # its own lockstep timeout, after closing the bag
    run = load_run(bag)
    assert not run.complete and min(run.counts[t] for t in LOOP) > 100
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": len(run.trajectory.time) * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_a_killed_recorder_loses_at_most_the_last_second(abc_yaml, prefix, tmp_path):
    """SIGKILL of the recorder mid-run: gyro_analyze recovers every flushed chunk into BAG.recovered.

    Before: a 0-byte mcap, nothing recoverable. The plant cannot run more than
    lockstep.recorder_window (48) steps ahead of what the recorder has taken in, so its last step
    bounds what the recorder had; what is recovered is at most ~1 s (a few thousand steps) short of it.
    """
    import re

    params, bag = _long_run(tmp_path, abc_yaml)
    names, procs = _start_loop(prefix, params)
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(2.0)
        procs["recorder_node"].kill()
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    code, err = results["plant_node"]
    assert code == 1 and "recorder" in err, results
    reached = int(re.search(r"step (\d+)", err).group(1))
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "was not finished by its recorder: recovered" in out.stderr and "INCOMPLETE" in out.stdout
    run = load_run(bag.with_name("bag.recovered"))
    steps = len(run.trajectory.time)
    print(f"recovered {steps} steps; the plant had reached {reached}")
    assert reached - 2_500 < steps <= reached + 1, (steps, reached)
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": steps * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_a_full_disk_stops_the_recorder_in_one_line_and_its_peers_within_seconds(abc_yaml, prefix, tmp_path):
    """The recorder's files may not grow past 1.5 MB (RLIMIT_FSIZE: EFBIG, as ENOSPC on a full disk).

    Not less: the limit holds for the process's Fast DDS shared-memory segment too (549,408 bytes);
    at 400 kB the recorder fell back to UDP and twice in twelve runs took over 1.5 s to start.

    Before: a traceback and a bag that could not be read, and peers that waited for their timeout.
    Now: one line naming the bag and the free space, exit 1; the peers stop on the recorder's
    stop message (not on their 3 s lockstep timeout); gyro_analyze recovers the steps on disk,
    which equal the pure loop's.
    """
    params, bag = _long_run(tmp_path, abc_yaml)
    domain = fresh_domain()
    procs = {n: start_node(prefix, n, params, domain=domain,
                           max_file_bytes=1_500_000 if n == "recorder_node" else None) for n in NODES}
    results = dict(zip(NODES, finish(list(procs.values()), timeout=60), strict=True))
    code, err = results["recorder_node"]
    errors = [line for line in err.splitlines() if "ERROR" in line]
    assert code == 1 and len(errors) == 1 and "Traceback" not in err, results
    assert f"cannot write the bag {bag}: File too large (" in errors[0], results
    assert "MiB free on its file system" in errors[0], errors
    for name in ("plant_node", "controller_node", "estimator_node"):
        code, err = results[name]
        assert code == 1 and "peer /recorder_node stopped (failed: cannot write the bag" in err, (name, err)
        assert "lockstep timeout" not in err, (name, err)
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "recovered" in out.stderr, out.stderr
    run = load_run(bag.with_name("bag.recovered"))
    steps = len(run.trajectory.time)
    assert steps >= 100, steps  # 1.5 MB hold ~1,400 steps (~1.07 kB a step); a chunk is flushed every 0.25 s
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": steps * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_peer_that_never_appears_gives_a_startup_timeout(abc_yaml, prefix, tmp_path):
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"lockstep.startup_timeout": 1.0}})]
    [(code, err)] = finish([start_node(prefix, "plant_node", params)])
    assert code == 1
    assert "startup timeout" in err and "no node publishes 'control' (the controller)" in err, err
    assert "subscribers of 'state': none (0 of 2)" in err, err


@pytest.mark.parametrize("node", ["plant_node", "controller_node", "estimator_node", "recorder_node"])
def test_use_sim_time_cannot_stop_the_watchdog(abc_yaml, prefix, tmp_path, node):
    """Before: with use_sim_time the watchdog ran on /clock, which nobody publishes here: the node hung."""
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"lockstep.startup_timeout": 1.0}})]
    start = time.monotonic()
    [(code, err)] = finish([start_node(prefix, node, params, ros_args=("-p", "use_sim_time:=true"))], timeout=20)
    assert code == 1 and "startup timeout: no progress for 1 s" in err, err
    assert time.monotonic() - start < 15


def test_the_recorder_survives_messages_it_cannot_store(harness, tmp_path):
    """Before: one state with a negative stamp killed the recorder (OverflowError in the writer and in close)."""
    from gyro_sim.bag.reader import open_bag
    from gyro_sim.bag.recorder_node import RecorderNode

    bag = tmp_path / "bag"
    h = harness((RecorderNode, {"recorder.path": str(bag)}))
    rec = h.nodes[0]
    state = h.publisher(JointState, STATE)
    h.spin(5.0, until=state.get_subscription_count)
    state.publish(STATE_CODEC.encode(-5_000_000, [0.0, 0.0, 0.0, 0.0]))  # t = -5 ms
    state.publish(STATE_CODEC.encode(0, [0.1, 0.2, 0.3, 0.4]))
    h.spin(5.0, until=lambda: rec.unstorable.get(STATE, 0) >= 1 and rec._counts[0] >= 1)
    assert rec.unstorable == {STATE: 1} and rec._counts[0] == 1 and not rec.finished.done()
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


@pytest.mark.parametrize("node", ["plant_node", "controller_node", "estimator_node"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_gives_a_clean_exit(abc_yaml, prefix, node, sig):
    proc = start_node(prefix, node, [abc_yaml])
    # its start-up line comes once its handlers are in (a fixed 1.5 s sleep lost the race on a loaded
    # machine: SIGTERM met the default action, exit -15)
    import select

    ready, _, _ = select.select([proc.stderr], [], [], 60.0)
    assert ready and "steps of dt" in proc.stderr.readline()
    time.sleep(0.5)  # spinning, waiting for its peers
    proc.send_signal(sig)
    [(code, err)] = finish([proc], timeout=10)
    assert code == 0, err
    assert "Traceback" not in err and "stopped by signal" in err


class Harness:
    """Nodes under test plus a probe node in one private context and executor."""

    def __init__(self, *nodes_and_overrides):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor("events", self.context)
        self.nodes = []
        for cls, overrides in nodes_and_overrides:
            overrides = {"lockstep.run_id": HARNESS_RUN, **overrides}
            node = cls(context=self.context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
            self.nodes.append(node)
            self.executor.add_node(node)
        self.probe = rclpy.create_node("probe", context=self.context)
        self.executor.add_node(self.probe)
        self.received: dict[str, list[bytes]] = {}

    def publisher(self, msg_class, topic):
        return self.probe.create_publisher(msg_class, topic, LOOP_QOS)

    def listen(self, msg_class, topic):
        self.received[topic] = []
        self.probe.create_subscription(msg_class, topic, self.received[topic].append, LOOP_QOS, raw=True)

    def spin(self, seconds: float, until=lambda: False):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        close_all(self.executor, self.nodes + [self.probe], self.context)
        self.executor = self.nodes = self.probe = None


@pytest.fixture
def harness():
    made = []

    def make(*nodes):
        made.append(Harness(*nodes))
        return made[-1]

    yield make
    for h in made:
        h.close()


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
    assert ctl.run_id is None and h.received[CONTROL] == [] and len(ctl._pending) == 2
    params.publish(String(data=run_parameters_text("/plant_node", {}, "plant", "r1")))
    h.spin(5.0, until=lambda: h.received[CONTROL])
    assert ctl.run_id == "r1" and ctl.codecs is ours
    assert [ours.control.decode(r)[0] for r in h.received[CONTROL]] == [0]  # its control carries the run id
    params.publish(String(data=run_parameters_text("/other/plant_node", {}, "plant", "r2")))
    state.publish(other.state.encode(ctl.cfg.dt_ns, [0.0] * 4))
    h.spin(2.0, until=lambda: ctl.foreign.get(STATE, 0) >= 2)
    assert ctl.run_id == "r1" and ctl.foreign == {STATE: 2} and len(h.received[CONTROL]) == 1
    assert ctl.rejected == {}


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


def test_a_bound_without_a_square_in_a_double_is_a_bound(abc_yaml):
    """safety.max_state = 1e300 (allowed: > 0) ran into OverflowError in the plant (max_state ** 2)."""
    run = run_graph([abc_yaml], overrides={"horizon": 0.05, "safety.max_state": 1e300})
    assert set(run.exit_codes.values()) == {0} and len(run.trajectory.time) == 50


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
        if damage == "truncate":
            data = data[: len(data) // 2]
        else:
            data[len(data) // 3 : len(data) // 3 + 4096] = b"\xff" * 4096
        mcap.write_bytes(bytes(data))
        line = _one_error_line(*_analyze(bad))
        assert str(bad) in line


@pytest.mark.parametrize("domains", ["different", "same"])
def test_two_runs_at_once_do_not_change_each_other(abc_yaml, prefix, tmp_path, domains):
    """Two loops side by side: in two domains, or in one with their own run ids (``lockstep.run_id``).

    Before: a second plant_node in the same domain raised no warning and the loops mixed. In one domain
    now each node uses its run's messages only, names the other plant, and both runs equal the pure
    loop bit for bit. (Two loops in one domain that both leave the run id to the plant are ambiguous:
    a node takes the first plant it hears; give them ids, or domains.)
    """
    runs = []
    domain = fresh_domain()
    for i in range(2):
        bag = tmp_path / f"bag{i}"
        params = [abc_yaml, write_yaml(tmp_path / f"p{i}.yaml", {
            "/**": {"horizon": 1.5, "lockstep.run_id": f"run{i}" if domains == "same" else ""},
            "plant_node": {"lockstep.subscribers": 3, "lockstep.recorder_window": 48,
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

    Before: a plausible foreign 'state' changed 9,476 of 10,000 controls and every node exited 0; a
    foreign progress count disabled the recorder's no-loss window (563 of 20,000 messages lost); the
    recorder stored foreign messages with the loop's, and gyro_analyze refused the bag; a flood of
    stale controls evicted the lockstep message from the keep-last queue and the loop hung until every
    node timed out. Last session: the run stopped at the first foreign message. Now the messages carry
    the run id, the foreign ones (another frame id) are ignored and counted, the second publisher is
    named at once, the recorder files them under '<topic>/set_aside' and gyro_analyze says how many it
    left out; readers keep all, so the flood (~10,000 messages a second) evicts nothing.
    """
    # Under the flood the in-process loop runs at ~125 steps/s (it reads every foreign control): 1,500
    # steps are ~12 s of it; the other intruders send every 10 ms and need a run of a few seconds.
    steps = 1_500 if topic == "control" else 8_000
    intruder = _intruder(topic)
    try:
        run = run_graph([abc_yaml], overrides={"horizon": steps * 1e-3}, bag=tmp_path / "bag")
    finally:
        intruder.kill()
        intruder.communicate()
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": steps * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state) and np.array_equal(run.trajectory.control, core.control)
    assert np.array_equal(run.trajectory.estimates, core.estimates)
    consumer = {"state": "controller_node", "recorder/progress": "plant_node", "control": "plant_node"}[topic]
    assert run.ignored[consumer][topic] >= 1, run.ignored  # the intruder was there during the run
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

    Before, the plant took it, ran ahead of the recorder's window, and the recorder filed the plant's own
    later messages under '*/set_aside' (1,718 of 4,000 steps missing) while every node exited 0. Now the
    real recorder's next progress repeats a step the forger confirmed: the plant rejects it while the topic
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

    Before, it was stored as the run's own and gyro_analyze reported law 'park' (the run used ABC). Now
    the recorder stores a document only once the node it names publishes its group's topic; this one is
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

    Before, it was stored and gyro_analyze reported a rho change that never happened. The node a document
    names knows what it sent: the controller stops the run, naming the topic's publishers, and the bag
    says so (gyro_analyze: "STOPPED before the end by /controller_node: …").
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

    Before, the plant followed whichever confirmed first; the intended bag had 0 steps and every node
    exited 0. Now its progress repeats the other's steps, and its run_parameters are a second recorder's:
    the run stops, naming both recorders.
    """
    other = start_node(prefix, "recorder_node", [abc_yaml], ros_args=["-r", "__node:=other_recorder"])
    try:
        time.sleep(2.0)  # it is up (its start-up timeout is 30 s)
        with pytest.raises(GraphError) as caught:
            run_graph([abc_yaml], overrides={"horizon": 100.0}, bag=tmp_path / "bag")
    finally:
        other.send_signal(signal.SIGINT)
        finish([other])
    # Whichever sees it first: the plant (two progress sequences) or a recorder (two recorders' documents).
    assert "/other_recorder" in str(caught.value) and "/recorder_node" in str(caught.value), str(caught.value)
    try:
        run = load_run(tmp_path / "bag")
    except BagError as exc:  # stopped at step 0: the bag has no whole step
        assert "the bag has no messages on" in str(exc)
        return
    done = len(run.trajectory.time)
    assert done < 100_000
    core = simulate(LoopConfig.from_files(abc_yaml, overrides={"horizon": max(done, 1) * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state[:done])


def test_a_killed_nodes_shared_memory_is_reclaimed_by_the_next_node_and_a_live_ones_is_not(abc_yaml, prefix):
    """A SIGKILLed node's Fast DDS segment stays in /dev/shm; the next node to start removes it.

    Before, it stayed until someone ran ``rm`` (the README said Fast DDS reclaims it; Fast DDS 2.14 does
    not). Each node's own segment lock is the ``fastrtps_*_el`` file it holds open (/proc/PID/fd), so the
    test knows which is whose even with another test run on the machine. The victim's lock file is aged
    past ``shm.MIN_AGE`` (a lock is judged only once older, so a starting participant is never taken for
    a dead one).
    """
    from helpers import stale_fastdds_segments

    from gyro_sim.ros.shm import MIN_AGE

    def held_by(pid: int) -> set[str]:
        names = set()
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("/dev/shm/fastrtps_") and target.endswith("_el") and "_port" not in target:
                names.add(Path(target).name)
        return names

    shm = Path("/dev/shm")
    before = {p.name for p in shm.iterdir()}
    since = time.time()
    domain = fresh_domain()
    live, victim = (start_node(prefix, "recorder_node", [abc_yaml], domain=domain) for _ in range(2))
    procs = [live, victim]
    try:
        deadline = time.monotonic() + 10
        while not (held_by(live.pid) and held_by(victim.pid)) and time.monotonic() < deadline:
            time.sleep(0.1)
        live_segments, victim_segments = held_by(live.pid), held_by(victim.pid)
        assert live_segments and victim_segments
        stale = {p.name for p in stale_fastdds_segments(since, before)}
        assert not stale & (live_segments | victim_segments)  # both alive: neither is stale
        victim.kill()
        victim.wait(timeout=10)
        victim_files = [shm / n for name in victim_segments for n in (name, name.removesuffix("_el"))]
        assert all(p.exists() for p in victim_files)  # what Fast DDS leaves behind
        aged = time.time() - 2 * MIN_AGE
        for p in victim_files:
            os.utime(p, (aged, aged))
        procs.append(start_node(prefix, "recorder_node", [abc_yaml], domain=domain))
        deadline = time.monotonic() + 20
        while any(p.exists() for p in victim_files) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(p.exists() for p in victim_files)
        assert all((shm / name).exists() for name in live_segments)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        results = finish(procs)
    assert "MiB of shared memory that dead Fast DDS participants left in /dev/shm" in results[2][1], results[2][1]


def test_four_nodes_with_only_the_params_file_record_every_step(abc_yaml, prefix, tmp_path):
    """Before: without -p lockstep.subscribers:=3 -p lockstep.recorder_window:=48 the recorder missed steps.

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


@pytest.mark.parametrize("victim", ["controller_node", "recorder_node"])
def test_a_node_stopped_cleanly_stops_its_peers_within_a_second(abc_yaml, prefix, tmp_path, victim):
    """Before: after a clean Ctrl-C of one node its peers waited the whole lockstep.timeout and exited 1.

    Now the stopped node says so on 'lockstep/stop'; its peers stop at once (exit 1: the run is not
    complete) and the recorder closes the bag, readable with every step it had.
    """
    params, bag = _long_run(tmp_path, abc_yaml, **{"lockstep.timeout": 10.0})
    names, procs = _start_loop(prefix, params)
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(1.0)
        procs[victim].send_signal(signal.SIGINT)
        stopped = time.monotonic()
        for p in procs.values():
            p.wait(timeout=8)  # far below the 10 s lockstep.timeout
        took = time.monotonic() - stopped
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    assert took < 3.0, (took, results)
    assert results[victim][0] == 0 and "stopped by signal" in results[victim][1]
    for name in set(names) - {victim}:
        code, err = results[name]
        assert code == 1 and f"peer /{victim} stopped (stopped by signal)" in err, (name, err)
    run = load_run(bag if victim != "recorder_node" else bag)
    assert not run.complete and len(run.trajectory.time) > 100


def test_every_node_reports_on_diagnostics_and_a_stalled_plant_goes_stale(abc_yaml, prefix, tmp_path):
    """Every node reports on /diagnostics; a stalled plant turns STALE.

    ~1 Hz wall from each node: OK with its step and rate while running; after a SIGKILL of the
    controller the plant's status turns STALE (no step for > 2 s) before its timeout.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    params, _ = _long_run(tmp_path, abc_yaml, **{"lockstep.timeout": 8.0})
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()
    context, probe, executor = _probe("diagnostics_probe", domain)
    seen: dict[str, list] = {}
    probe.create_subscription(DiagnosticArray, "/diagnostics",
                              lambda m: [seen.setdefault(s.name, []).append(s) for s in m.status], 100)
    procs = dict(zip(names, (start_node(prefix, n, params, domain=domain) for n in names), strict=True))
    try:
        def step_of(status) -> int:
            return int(next((kv.value for kv in status.values if kv.key == "step"), "0"))

        end = time.monotonic() + 30  # the loop runs (every node past step 0), each node has reported 3 times
        while (len(seen) < 4 or min(len(v) for v in seen.values()) < 3
               or min(step_of(v[-1]) for v in seen.values()) == 0):
            assert time.monotonic() < end, {k: v[-1] for k, v in seen.items()}
            executor.spin_once(timeout_sec=0.1)
        running = {name: statuses[-1] for name, statuses in seen.items()}
        procs["controller_node"].kill()
        end = time.monotonic() + 6
        stale = None
        while stale is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
            stale = next((s for s in seen["gyro_loop: plant_node"] if s.level == DiagnosticStatus.STALE), None)
    finally:
        for p in procs.values():
            p.kill()
        finish(list(procs.values()))
        close_all(executor, [probe], context)
    assert set(running) == {f"gyro_loop: {n}" for n in names}
    for status in running.values():
        values = {kv.key: kv.value for kv in status.values}
        # The one WARN a healthy run may show: the plant's recorder more than 32 of its 48 steps behind
        # (seen in 1 of 10 suite runs on a loaded machine); any other WARN or level fails.
        lagging = status.name == "gyro_loop: plant_node" and status.message.startswith("the recorder lags")
        assert (status.level == DiagnosticStatus.OK and status.message == "running") or (
            status.level == DiagnosticStatus.WARN and lagging), status
        assert int(values["step"]) > 0 and float(values["steps_per_s"]) > 100, values
    plant = {kv.key: kv.value for kv in running["gyro_loop: plant_node"].values}
    assert 0 <= int(plant["recorder_backlog"]) <= 48
    estimator = {kv.key: kv.value for kv in running["gyro_loop: estimator_node"].values}
    assert estimator["omega_stddev_rad_s"] == "n/a" and "omega_estimate_rad_s" in estimator
    assert stale is not None and stale.message.startswith("no step for")


def test_run_time_changes_are_recorded_with_their_step_and_analysed(abc_yaml, prefix, tmp_path):
    """Before: `ros2 param set … robust.rho 5.0` took effect but the bag still said rho = 0."""
    from rclpy.parameter_client import AsyncParameterClient

    params, bag = _long_run(tmp_path, abc_yaml, horizon=8.0)
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()
    context, probe, executor = _probe("param_probe", domain)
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
    assert change["node"] == "/controller_node" and change["changes"] == {"robust.rho": 5.0} and 0 < k < 8000
    assert f"takes effect at step {k}" in results["controller_node"][1]
    unchanged = simulate(LoopConfig.from_files(*params))
    assert np.array_equal(run.trajectory.control[:k], unchanged.control[:k])
    assert not np.array_equal(run.trajectory.control[k:], unchanged.control[k:])
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and f"step {k} (t = {k * 1e-3:g}): /controller_node: robust.rho = 5.0" in out.stdout
