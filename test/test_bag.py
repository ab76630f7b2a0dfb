"""Recorder and offline analysis: complete bags, signals, replay = live, independent readers."""

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import finish, start_node, wait_until_recording, write_yaml
from rosbags.highlevel import AnyReader

from gyro_sim.bag.reader import load_run
from gyro_sim.core.parameters import RECORDER_WINDOW
from gyro_sim.graph import run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.topics import CLOCK, CONTROL, ESTIMATES, PARAMETERS, STATE
from gyro_sim.tools.analyze import analyze

pytestmark = pytest.mark.ros  # every test here starts DDS participants

OVERRIDES = {"horizon": 2.0, "disturbance.noise_std": 1.0}
LOOP = (STATE, ESTIMATES, CONTROL, CLOCK)


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def recorded(request, tmp_path_factory):
    """One graph run recorded in each storage, with the core loop of the same config."""
    abc = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
    bag = tmp_path_factory.mktemp(request.param) / "run"
    run_graph([abc], overrides=OVERRIDES, bag=bag, storage=request.param)
    cfg = LoopConfig.from_files(abc, overrides=OVERRIDES)
    return bag, cfg, simulate(cfg), request.param


def test_bag_holds_every_message_with_sim_time_stamps(recorded):
    bag, cfg, _, storage = recorded
    with AnyReader([bag]) as reader:
        names = {c.topic for c in reader.connections}
        assert {"/state", "/control", "/estimates", "/clock", "/run_parameters"} <= names  # absolute, as rosbag2
        topics = {c.topic.removeprefix("/") if c.topic != CLOCK else c.topic: c.msgtype for c in reader.connections}
        stamps = {t: [] for t in topics}
        for conn, timestamp, _ in reader.messages():
            stamps[conn.topic.removeprefix("/") if conn.topic != CLOCK else conn.topic].append(timestamp)
    assert topics[STATE] == "sensor_msgs/msg/JointState"
    assert topics[CONTROL] == "geometry_msgs/msg/WrenchStamped"
    assert topics[CLOCK] == "rosgraph_msgs/msg/Clock"
    expected = list(np.arange(cfg.steps) * cfg.dt_ns)
    for topic in LOOP:
        assert stamps[topic] == expected, topic
    assert len(stamps[PARAMETERS]) == 4  # plant, controller, estimator, recorder
    meta = (bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and f"storage_identifier: {storage}" in meta
    assert "ros_distro: jazzy" in meta  # before: 'rosbags'
    import yaml

    info = yaml.safe_load(meta)["rosbag2_bagfile_information"]["topics_with_message_count"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"] for t in info}
    qos = {k: yaml.safe_load(v) if isinstance(v, str) else v for k, v in qos.items()}
    state = qos["/state"][0]
    assert (state["reliability"], state["durability"], state["depth"]) == (
        "reliable", "transient_local", 64)


def test_replayed_metrics_equal_live_core_loop(recorded):
    bag, cfg, core, _ = recorded
    run = load_run(bag)
    assert run.complete
    assert np.array_equal(run.cfg.plant.stiffness, cfg.plant.stiffness) and run.cfg.law == cfg.law
    assert np.array_equal(run.trajectory.state, core.state)
    assert np.array_equal(run.trajectory.estimates, core.estimates)
    live = summarize(core, cfg)
    replay = analyze(bag)
    assert replay.parameter_changes == [] and replay.stops == []
    assert json.dumps(replay.metrics.to_dict(), sort_keys=True) == json.dumps(live.to_dict(), sort_keys=True)


@pytest.mark.parametrize("recorded", ["mcap"], indirect=True)
def test_mcap_bag_is_readable_without_rosbags(recorded):
    bag, cfg, core, _ = recorded
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts, first, last = {}, None, None
    [path] = bag.glob("*.mcap")
    with open(path, "rb") as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            topic = channel.topic if channel.topic == CLOCK else channel.topic.removeprefix("/")
            counts[topic] = counts.get(topic, 0) + 1
            if topic == STATE:
                first = first or msg
                last = msg
    assert {t: counts[t] for t in LOOP} == {t: cfg.steps for t in LOOP}
    assert list(first.position) + list(first.velocity) == core.state[0].tolist()
    assert list(last.position) + list(last.velocity) == core.state[-1].tolist()
    assert list(last.name) == ["x", "y"]


def test_gyro_analyze_writes_table_json_and_figures(recorded, tmp_path, mplcleanup):
    from gyro_sim.tools.analyze import main

    bag, cfg, _, _ = recorded
    assert main([str(bag), "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["steps"] == cfg.steps
    assert metrics["omega_z"]["estimate_rad_s"] == pytest.approx(metrics["omega_z"]["estimate"] * 1000.0)
    for name in ("tracking_error.png", "estimates.png", "control.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name


SIGNAL_CASES = [("mcap", signal.SIGINT, "recorder"), ("sqlite3", signal.SIGTERM, "recorder"),
                ("mcap", signal.SIGTERM, "run"), ("sqlite3", signal.SIGINT, "run")]


@pytest.mark.parametrize("storage,sig,target", SIGNAL_CASES,
                         ids=[f"{s}-{g.name}-{t}" for s, g, t in SIGNAL_CASES])
def test_bag_is_complete_after_signal(abc_yaml, prefix, tmp_path, storage, sig, target):
    bag = tmp_path / "bag"
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {
        "/**": {"horizon": 1000.0, "lockstep.timeout": 3.0},
        "plant_node": {"lockstep.subscribers": 3, "lockstep.recorder_window": RECORDER_WINDOW},
        "recorder_node": {"recorder.path": str(bag), "recorder.storage": storage},
    })]
    procs = [start_node(prefix, n, params) for n in ("recorder_node", "plant_node", "controller_node",
                                                      "estimator_node")]
    try:
        wait_until_recording(bag, procs)
        time.sleep(1.0)  # let it record a few thousand steps
        for p in procs if target == "run" else procs[:1]:
            p.send_signal(sig)
    finally:
        results = finish(procs)
    code, err = results[0]
    assert code == 0 and "Traceback" not in err, err
    run = load_run(bag)  # raises if metadata or messages are missing
    assert not run.complete
    counts = [run.counts[t] for t in LOOP]
    # A stop falls between messages of a step; θ_{k+1} goes out with x_k, so topics differ by 2 at rest,
    # and by one more when the stop (checked between executor slices, never inside a callback) comes
    # while the recorder has taken one topic's newest message and not yet another's (seen: 1434-1437).
    assert min(counts) >= 100 and max(counts) - min(counts) <= 3, counts
    # Every step up to the last complete one is there, in order.
    assert len(run.trajectory.time) == min(counts)
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": min(counts) * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_a_namespaced_run_records_and_analyses_as_such(abc_yaml, prefix, tmp_path):
    """Topics are recorded by their absolute names, so a namespaced run's bag keeps its namespace."""
    from helpers import fresh_domain

    bag = tmp_path / "bag"
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"horizon": 1.0},
                                                        "/**/recorder_node": {"recorder.path": str(bag)}})]
    domain = fresh_domain()
    remap = ("-r", "__ns:=/gyro1", "-r", "/clock:=/gyro1/clock")
    procs = [start_node(prefix, n, params, domain=domain, ros_args=remap)
             for n in ("recorder_node", "plant_node", "controller_node", "estimator_node")]
    results = finish(procs, timeout=60)
    assert all(code == 0 for code, _ in results), results
    with AnyReader([bag]) as reader:
        names = {c.topic for c in reader.connections}
    assert {"/gyro1/state", "/gyro1/control", "/gyro1/estimates", "/gyro1/clock"} <= names, names
    run = load_run(bag)
    assert run.complete and run.counts[CLOCK] == 1000 and "/gyro1/plant_node" in run.parameters
    assert np.array_equal(run.trajectory.state, simulate(LoopConfig.from_files(*params)).state)


def test_a_partial_recording_gives_its_longest_run_of_steps_on_every_topic():
    """A late recorder that lost messages: its trajectory is the longest run of steps on every topic.

    The latest of equal runs; never an empty trajectory: a bag with no step on every topic is a ValueError.
    """
    from gyro_sim.bag.trajectory import trajectory_from_raw
    from gyro_sim.loop.schema import SCHEMA
    from gyro_sim.ros.topics import run_codecs

    cfg = LoopConfig.from_values(SCHEMA.resolve([("horizon", 0.1)]))  # 100 steps
    codecs = run_codecs("run")
    core = simulate(cfg)

    def raw(steps_by_topic):
        enc = {STATE: lambda k: codecs.state.encode(k * cfg.dt_ns, core.state[k]),
               CONTROL: lambda k: codecs.control.encode(k * cfg.dt_ns, (*core.control[k], 0.0)),
               ESTIMATES: lambda k: codecs.estimates.encode(k * cfg.dt_ns, np.append(core.estimates[k],
                                                                                     core.estimate_stddev[k]))}
        return {t: [enc[t](k) for k in steps] for t, steps in steps_by_topic.items()}

    # state from 10, control from 12 with step 13 lost, estimates from 11 with 40-49 lost: run 50..99
    traj = trajectory_from_raw(raw({STATE: range(10, 100), CONTROL: [12, *range(14, 100)],
                                    ESTIMATES: [*range(11, 40), *range(50, 100)]}), cfg, complete=False)
    assert round(traj.time[0] / cfg.dt) == 50 and len(traj.time) == 50
    assert np.array_equal(traj.state, core.state[50:]) and np.array_equal(traj.control, core.control[50:])
    assert np.array_equal(traj.estimates, core.estimates[50:])
    with pytest.raises(ValueError, match="no step has its message on every topic"):
        trajectory_from_raw(raw({STATE: range(10, 20), CONTROL: range(20, 30), ESTIMATES: range(10, 30)}), cfg,
                            complete=False)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_writer_flushes_and_finishes_as_rosbag2(tmp_path, storage):
    """``BagWriter``: what it flushed is recoverable without the bag's end; ``close`` writes rosbag2's metadata.

    Both use rosbags' internals (the module's docstring): a rosbags upgrade that moves them fails here first,
    by name, not inside a recorder.
    """
    from gyro_sim.bag.recover import recover, unfinished
    from gyro_sim.bag.writer import BagWriter
    from gyro_sim.ros.topics import STATE_CODEC

    def state(k):
        return STATE_CODEC.encode(k * 1000, [float(k), 0.0, 0.0, 0.0])

    bag = BagWriter(tmp_path / "bag", storage)
    bag.add(STATE, "/state", STATE_CODEC.msgtype, 64)
    assert STATE in bag and CONTROL not in bag
    for k in range(10):
        bag.write(STATE, k * 1000, state(k))
    bag.flush()
    assert unfinished(tmp_path / "bag")
    recovered = recover(tmp_path / "bag", tmp_path / "copy")
    assert recovered.messages == {"/state": 10}
    for k in range(10, 20):
        bag.write(STATE, k * 1000, state(k))
    bag.close()
    bag.close()
    bag.write(STATE, 20_000, state(20))  # after the end: nothing
    assert "ros_distro: jazzy" in (tmp_path / "bag" / "metadata.yaml").read_text()
    with AnyReader([tmp_path / "bag"]) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == [k * 1000 for k in range(20)]
