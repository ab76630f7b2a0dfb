"""Bag replay: bit-for-bit re-estimation, counts and order, real-time spacing, mismatch errors."""

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from gyro_sim.bag.player_node import PlayerNode
from gyro_sim.bag.reader import load_run, read_raw
from gyro_sim.graph import run_graph
from gyro_sim.ros.cdr import stamp_ns
from gyro_sim.ros.messages import message_class
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import close_all, make_executor
from gyro_sim.ros.topics import LOOP_TOPICS
from gyro_sim.tools.replay import reestimate

pytestmark = pytest.mark.ros  # every test here starts DDS participants

TOPICS = [t.name for t in LOOP_TOPICS]


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    abc = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
    path = tmp_path_factory.mktemp("replay") / "bag"
    run_graph([abc], overrides={"horizon": 1.5, "disturbance.noise_std": 1.0}, bag=path)
    return path


def test_reestimation_reproduces_the_recorded_estimates_bit_for_bit(bag, tmp_path):
    new_bag, summary = reestimate(bag, tmp_path / "same", {})
    assert summary["identical"]
    assert np.array_equal(load_run(new_bag).trajectory.estimates, load_run(bag).trajectory.estimates)


def test_reestimation_refuses_a_non_empty_directory_unless_forced(bag, tmp_path, capfd, mplcleanup):
    """--out DIR must be empty, or with --force DIR/bag an earlier run's bag; user files stay either way."""
    from gyro_sim.tools.replay import main

    out = tmp_path / "used"
    (out / "bag").mkdir(parents=True)
    (out / "bag" / "precious.txt").write_text("mine")
    assert main([str(bag), "--reestimate", "--out", str(out)]) == 2
    err = capfd.readouterr().err
    assert "not empty" in err and "--force" in err and len(err.strip().splitlines()) == 1, err
    assert (out / "bag" / "precious.txt").read_text() == "mine"
    assert main([str(bag), "--reestimate", "--out", str(out), "--force"]) == 2
    err = capfd.readouterr().err
    assert "is not a bag of an earlier run" in err and len(err.strip().splitlines()) == 1, err
    assert (out / "bag" / "precious.txt").read_text() == "mine"
    (out / "bag" / "precious.txt").unlink()
    (out / "bag").rmdir()
    assert not any(out.iterdir())  # the refusals wrote nothing
    assert main([str(bag), "--reestimate", "--out", str(out)]) == 0
    assert main([str(bag), "--reestimate", "--out", str(out), "--force"]) == 0  # an earlier run's bag: replaced
    assert load_run(out / "bag").complete
    assert main([str(bag), "--params-out", str(tmp_path / "no" / "such" / "dir.yaml")]) == 2
    assert "--params-out" in capfd.readouterr().err


def test_a_run_behind_a_pick_off_is_re_estimated_from_what_its_loop_measured(tmp_path):
    """Behind a pick-off the estimator is the Kalman filter on 'measured_position': that is what is replayed.

    (It replayed 'state' alone: the filter waited for samples that never came and the player stopped at its
    10 s lockstep timeout, "no reply on 'estimates'", exit codes -1.) With no overrides the estimates are the
    recorded ones bit for bit; with a shorter memory they differ, on the same samples.
    """
    config = Path(__file__).resolve().parents[1] / "config"
    bag = tmp_path / "bag"
    run_graph([config / "abc.yaml", config / "gyros" / "good_front_end.yaml"], overrides={"horizon": 1.0}, bag=bag)
    recorded = load_run(bag)
    assert recorded.cfg.readout is not None and recorded.cfg.estimator_method == "kalman"
    same, summary = reestimate(bag, tmp_path / "same", {})
    assert summary["identical"] and np.array_equal(load_run(same).trajectory.estimates, recorded.trajectory.estimates)
    shorter, summary = reestimate(bag, tmp_path / "shorter", {"estimator.output_time": 2.0})
    assert not summary["identical"] and load_run(shorter).cfg.values["estimator.output_time"] == 2.0
    (measured, _), (replayed, _) = read_raw(bag, ["measured_position"]), read_raw(shorter, ["measured_position"])
    assert len(measured["measured_position"]) == 1000 and replayed == measured


def test_reestimation_with_other_gains_gives_a_new_trajectory_and_a_figure(bag, tmp_path, capfd, mplcleanup):
    out = tmp_path / "gamma10"
    new_bag, summary = reestimate(bag, out, {"adaptation.gamma_omega": 10.0})
    assert not summary["identical"]
    new, old = load_run(new_bag), load_run(bag)
    assert new.cfg.adaptation_gains.gamma_omega == 10.0 and old.cfg.adaptation_gains.gamma_omega == 100.0
    assert np.array_equal(new.trajectory.state, old.trajectory.state)  # open loop: the state is replayed
    # Open loop, Ω̂ is linear in γ_Ω (its law does not involve Ω̂): 10x smaller, to rounding.
    np.testing.assert_allclose(new.trajectory.estimates[:, 6], old.trajectory.estimates[:, 6] / 10, rtol=1e-9,
                               atol=1e-15)
    assert (out / "estimates_compare.png").stat().st_size > 20_000
    from gyro_sim.tools.analyze import main

    capfd.readouterr()
    assert main([str(new_bag), "--compare", str(bag), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / "estimates_compare.png").stat().st_size > 20_000
    # The comparison table: same state (open loop), so the same tracking error; Ω̂ 10x smaller.
    table = capfd.readouterr().out.split("comparison")[1].splitlines()
    rows = {line[:28].strip(): line[28:].split() for line in table[1:] if line.strip()}
    assert rows["RMS e1 x"][2] == "1" and rows["peak |u| y"][2] == "1"
    a, b, ratio = (float(v) for v in rows["Ω̂ at the end [rad/s]"])
    assert ratio == pytest.approx(0.1, rel=1e-6) and a == pytest.approx(b / 10, rel=1e-4)


def test_an_old_run_is_re_read_with_least_squares(bag, tmp_path, capfd, mplcleanup):
    """The gradient run's state and control, replayed into the least-squares estimator (open loop).

    Its final Ω̂ is within 4 × the run's Cramér–Rao bound and comes with a 1σ, which
    gyro_analyze prints beside the bound.
    """
    new_bag, summary = reestimate(bag, tmp_path / "ls", {"estimator.method": "least_squares"})
    from gyro_sim.loop.metrics import summarize
    from gyro_sim.tools.analyze import main

    new = load_run(new_bag)
    assert new.cfg.estimator_method == "least_squares" and np.array_equal(new.trajectory.state,
                                                                          load_run(bag).trajectory.state)
    w = summarize(new.trajectory, new.cfg).estimates.omega_z
    assert w.stddev_rad_s > 0 and abs(w.error_rad_s) <= 4 * w.bound_rad_s, w
    assert main([str(new_bag)]) == 0
    line = next(x for x in capfd.readouterr().out.splitlines() if x.startswith("angular rate estimate"))
    assert " ± " in line and "(1σ; bound " in line, line


def _play(bag: Path, **params) -> tuple[dict[str, list[int]], dict[str, list[float]], int]:
    """Play in this process with a probe subscribed to every topic; return stamps and arrival times."""
    context = Context()
    rclpy.init(context=context)
    nodes, executor = [], None
    stamps = {t: [] for t in params.get("topics", TOPICS)}
    arrivals = {t: [] for t in stamps}
    try:
        probe = rclpy.create_node("probe", context=context)
        for t in LOOP_TOPICS:
            if t.name in stamps:
                def got(raw, topic=t.name):
                    arrivals[topic].append(time.monotonic())
                    stamps[topic].append(stamp_ns(raw))
                probe.create_subscription(message_class(t.msgtype), t.name, got, LOOP_QOS, raw=True)
        player = PlayerNode(context=context, parameter_overrides=[
            Parameter("player.bag", value=str(bag))] + [Parameter(f"player.{k}", value=v) for k, v in params.items()])
        nodes = [probe, player]
        executor = make_executor("events", context)
        for n in nodes:
            executor.add_node(n)
        deadline = time.monotonic() + 60
        # One loop until the player is done and every message it played has arrived, so that
        # arrival times are never taken by a second, later loop.
        while time.monotonic() < deadline and (
                not player.finished.done() or sum(map(len, stamps.values())) < sum(player.played.values())):
            executor.spin_once(timeout_sec=0.05)
        return stamps, arrivals, player.finished.result()
    finally:
        close_all(executor, nodes, context)


def _bag_stamps(bag: Path) -> dict[str, list[int]]:
    raw, _ = read_raw(bag)
    return {t: [stamp_ns(r) for r in raw[t]] for t in TOPICS}


def test_fast_replay_preserves_counts_and_order(bag):
    stamps, _, code = _play(bag, mode="fast")
    assert code == 0
    assert stamps == _bag_stamps(bag)  # every message, each topic in the recorded order


def test_start_and_stop_select_a_time_window(bag):
    stamps, _, code = _play(bag, mode="fast", topics=["state"], start_time=0.5e-3, stop_time=0.7e-3)
    assert code == 0
    expected = [s for s in _bag_stamps(bag)["state"] if 500_000 <= s <= 700_000]  # stamps in physical time: 1 µs a step
    assert stamps["state"] == expected and len(expected) == 201


def test_realtime_replay_keeps_the_recorded_spacing(bag):
    """Rate 0.5e-3: 0.4 ms of sim time (400 steps of 1 µs) take 0.8 s.

    Stated tolerance: the pace (least-squares slope of arrival time on stamp) within 5 % of 2,000 wall
    seconds per sim second; no message early (> 2 ms before its due time) and 95 % of them within
    10 ms of it: beside a second test suite one message in 400 came 73 ms late (the OS did not run the
    player or this test for that long), so neither every message nor the last one alone decides.
    """
    stamps, arrivals, code = _play(bag, mode="realtime", rate=0.5e-3, topics=["/clock"], stop_time=0.4e-3)
    assert code == 0
    t = np.array(arrivals["/clock"])
    s = (np.array(stamps["/clock"]) - stamps["/clock"][0]) * 1e-9
    assert len(t) == 401
    pace = np.polyfit(s, t - t[0], 1)[0]
    assert abs(pace - 2000.0) < 100.0, pace
    lateness = (t - t[0]) - s / 0.5e-3
    dev = lateness - np.median(lateness)
    assert dev.min() > -0.002 and np.mean(np.abs(dev) < 0.010) >= 0.95, np.sort(np.abs(dev))[-5:]


def _replay_cli(*args) -> tuple[int, str]:
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("gyro_loop")) / "lib" / "gyro_loop" / "gyro_replay"
    proc = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=60)
    return proc.returncode, proc.stderr


def test_a_bag_without_what_the_consumer_needs_is_one_clear_error(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    other = tmp_path / "other"
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("state", "std_msgs/msg/String", typestore=get_typestore(Stores.ROS2_JAZZY))
        w.write(conn, 1, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00")
    code, err = _replay_cli(other, "--mode", "fast")
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, err
    assert "'state'" in lines[0] and "std_msgs/msg/String" in lines[0] and "sensor_msgs/msg/JointState" in lines[0]
    code, err = _replay_cli(other, "--mode", "fast", "--topics", "estimates")
    assert code == 2 and "no topic 'estimates' (sensor_msgs/msg/JointState)" in err, err
    code, err = _replay_cli(other, "--reestimate", "--out", tmp_path / "x")
    assert code == 2 and "gyro_replay: error:" in err and "Traceback" not in err, err


def test_reestimation_never_destroys_its_source_or_follows_a_link(bag, tmp_path, capfd):
    """DIR/bag the source bag itself, or a symlink; a -p value with a YAML tag: one error line each, nothing removed."""
    import shutil

    from gyro_sim.tools.replay import main

    source = tmp_path / "run"
    shutil.copytree(bag, source / "bag")
    before = sorted(p.name for p in (source / "bag").iterdir())
    assert main([str(source / "bag"), "--reestimate", "--out", str(source), "--force"]) == 2
    err = capfd.readouterr().err
    assert "is where the source bag" in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in (source / "bag").iterdir()) == before and load_run(source / "bag").complete
    assert not (source / "recorded_parameters.yaml").exists()  # nothing written before the refusal
    out = tmp_path / "linked"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("keep")
    (out / "bag").symlink_to(elsewhere)
    assert main([str(bag), "--reestimate", "--out", str(out), "--force"]) == 2
    err = capfd.readouterr().err
    assert "is a symbolic link" in err and len(err.strip().splitlines()) == 1, err
    assert (elsewhere / "keep.txt").read_text() == "keep"
    assert main([str(bag), "--reestimate", "--out", str(tmp_path / "tagged"), "-p",
                 "robust.rho=!!python/object/apply:os.system ['true']"]) == 2
    err = capfd.readouterr().err
    assert "not a YAML value" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_the_player_says_at_once_what_it_waits_for(tmp_path):
    """``gyro_replay BAG --mode fast`` with nothing subscribed waited 30 s without a word, then failed."""
    import select
    import signal
    import time

    from ament_index_python.packages import get_package_prefix

    from gyro_sim.tools.simulate import main as gyro_simulate

    bag = tmp_path / "bag"
    assert gyro_simulate([str(Path(__file__).resolve().parents[1] / "config" / "abc.yaml"), "--horizon", "1",
                          "--bag", str(bag), "--quiet"]) == 0
    exe = Path(get_package_prefix("gyro_loop")) / "lib" / "gyro_loop" / "gyro_replay"
    proc = subprocess.Popen([str(exe), str(bag), "--mode", "fast"], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    said, deadline = "", time.monotonic() + 15.0
    try:
        assert proc.stderr is not None
        while "waiting for" not in said and time.monotonic() < deadline:
            if select.select([proc.stderr], [], [], 0.5)[0]:
                said += proc.stderr.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert "4000 messages of state, estimates, control, /clock from" in said, said
    assert "(fast); waiting for 1 subscriber(s) of each (start-up timeout 30 s)" in said, said
