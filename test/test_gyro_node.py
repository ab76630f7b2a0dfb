"""gyro_node, the live gyro: paced to /clock or wall time, the robot's true rate, one axis or three, REP 145."""

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from gyro_sim.core.parameters import ParameterError
from gyro_sim.gyro_node import IMU_QOS, TRUTH_QOS, GyroNode
from gyro_sim.loop.live import LiveGyro, axis_seed
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import ImuCodec
from gyro_sim.ros.runtime import close_all, make_executor
from gyro_sim.tools import simulate as simulate_tool

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
LEAST_SQUARES = {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0],
                 "noise.temperature": 300.0, "disturbance.noise_std": 0.0}
"""The paper's device at 300 K behind least squares (config/gyros/paper_300k.yaml): a stated 1σ."""
GRADIENT = {"disturbance.noise_std": 1.0}
"""The paper's gradient law on its held noise: the stated variance imu.rate_variance."""


def yaml_value(value):
    return "[" + ", ".join(map(repr, value)) + "]" if isinstance(value, list) else repr(value)


def overlay(path: Path, values: dict) -> Path:
    """A params file of ``values`` (one /** block), for gyro_simulate."""
    lines = ["/**:", "  ros__parameters:"] + [f"    {name}: {yaml_value(v)}" for name, v in values.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def publish_clock(publisher, times_ms) -> None:
    """/clock at each of ``times_ms`` [ms], in order."""
    for t_ms in times_ms:
        tick = Clock()
        tick.clock.sec, tick.clock.nanosec = divmod(t_ms * 1_000_000, 1_000_000_000)
        publisher.publish(tick)


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Gyro:
    """A gyro_node with a probe in a private context, spun by the test."""

    def __init__(self, overrides: dict):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor("events", self.context)
        try:
            self.node = GyroNode(context=self.context, cli_args=["--ros-args", "--params-file", str(CONFIG)],
                                 parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        except Exception:
            close_all(self.executor, [], self.context)
            raise
        self.probe = rclpy.create_node("probe", context=self.context)
        self.imu: list[Imu] = []
        self.probe.create_subscription(Imu, "imu", self.imu.append, IMU_QOS)
        for node in (self.node, self.probe):
            self.executor.add_node(node)

    def spin(self, seconds: float, until=lambda: False) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if until():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return until()

    def close(self):
        self.node.close_outputs()
        close_all(self.executor, [self.node, self.probe], self.context)


@pytest.fixture
def gyro():
    made = []

    def make(overrides):
        made.append(Gyro(overrides))
        return made[-1]

    yield make
    for g in made:
        g.close()


def truth_samples(count: int, spacing_ns: int) -> list[tuple[int, tuple[float, float, float]]]:
    """A robot's angular velocity [rad/s], off the control grid by 333 ns (the first period at or after rounds)."""
    return [(j * spacing_ns + 333, (0.5 * math.cos(j / 5), -2.0 + 0.1 * j, 10.0 + 5.0 * math.sin(j / 3)))
            for j in range(count)]


@pytest.mark.ros
@pytest.mark.parametrize("loop", [GRADIENT, LEAST_SQUARES], ids=["gradient", "least_squares"])
def test_on_sim_time_the_imu_equals_gyro_simulate_for_the_same_rate_samples_bit_for_bit(gyro, loop, tmp_path):
    samples = truth_samples(25, 2_000_000)  # a sample every 2 ms over 50 ms
    g = gyro({**loop, "use_sim_time": True, "gyro.truth_topic": "truth", "gyro.truth_type": "vector3"})
    truth = g.probe.create_publisher(Vector3Stamped, "truth", TRUTH_QOS)
    clock = g.probe.create_publisher(Clock, "/clock", TRUTH_QOS)
    try:
        assert g.spin(10.0, lambda: truth.get_subscription_count() >= 1 and clock.get_subscription_count() >= 1)
        for stamp, (x, y, z) in samples:
            msg = Vector3Stamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
            truth.publish(msg)
        assert g.spin(10.0, lambda: g.node.truth_received == len(samples))  # all in before the clock starts
        publish_clock(clock, range(51))  # /clock 0 … 50 ms, 1 ms apart: the gyro starts at the first
        assert g.spin(30.0, lambda: len(g.imu) >= 50), f"{len(g.imu)} imu messages"
    finally:
        g.close()
    rate_in = tmp_path / "rate_in.csv"
    rate_in.write_text("t_s,omega_z_rad_s\n" + "".join(f"{s / 1e9:.9f},{z!r}\n" for s, (_, _, z) in samples))
    rate_out = tmp_path / "rate.csv"
    assert simulate_tool.main([str(CONFIG), str(overlay(tmp_path / "loop.yaml", loop)), "--horizon", "50.0",
                               "--rate-in", str(rate_in), "--rate-out", str(rate_out), "--quiet"]) == 0
    rows = [line.split(",") for line in rate_out.read_text().splitlines()[1:]]
    assert len(rows) == 50 and len(g.imu) == 50
    assert [stamp_of(m) for m in g.imu] == [round(float(t) * 1e9) for t, _, _ in rows]
    assert [m.angular_velocity.z for m in g.imu] == [float(r) for _, r, _ in rows]  # bit for bit
    assert [m.angular_velocity_covariance[8] for m in g.imu] == [float(v) for _, _, v in rows]
    if loop is GRADIENT:
        assert {m.angular_velocity_covariance[8] for m in g.imu} == {1.2e7}  # imu.rate_variance
    else:  # least squares' own 1σ² (noise and the lag of the changing rate), sample by sample
        variances = [m.angular_velocity_covariance[8] for m in g.imu]
        assert len(set(variances)) == 50 and max(variances) < 1e3
    last = g.imu[-1]  # REP 145: the axes it does not sense, the fields it does not estimate
    assert last.header.frame_id == "imu_link"
    assert (last.angular_velocity.x, last.angular_velocity.y) == (0.0, 0.0)
    assert list(last.angular_velocity_covariance)[:5] == [ImuCodec.UNMEASURED, 0.0, 0.0, 0.0, ImuCodec.UNMEASURED]
    assert last.orientation_covariance[0] == -1.0 and last.linear_acceleration_covariance[0] == -1.0


@pytest.mark.ros
@pytest.mark.parametrize("kind", ["imu", "odometry"])
def test_the_triad_takes_each_component_of_a_robots_ground_truth(gyro, kind):
    g = gyro({**LEAST_SQUARES, "use_sim_time": True, "gyro.axes": ["x", "y", "z"], "gyro.tolerance": 0.02,
              "gyro.truth_topic": "ground_truth", "gyro.truth_type": kind, "imu.rate": 500.0})
    cls = Imu if kind == "imu" else Odometry
    truth = g.probe.create_publisher(cls, "ground_truth", TRUTH_QOS)
    clock = g.probe.create_publisher(Clock, "/clock", TRUTH_QOS)
    rates = (3.0, -7.0, 12.0)
    try:
        assert g.spin(10.0, lambda: truth.get_subscription_count() >= 1 and clock.get_subscription_count() >= 1)
        msg = cls()
        w = msg.angular_velocity if kind == "imu" else msg.twist.twist.angular
        w.x, w.y, w.z = rates
        truth.publish(msg)  # stamped 0: from the first period on
        assert g.spin(10.0, lambda: g.node.truth_received == 1)
        publish_clock(clock, range(0, 101, 5))
        assert g.spin(60.0, lambda: len(g.imu) >= 50), f"{len(g.imu)} imu messages"
        report = g.node.report().status[0]
    finally:
        g.close()
    last = g.imu[-1]
    got = (last.angular_velocity.x, last.angular_velocity.y, last.angular_velocity.z)
    sd = np.sqrt([last.angular_velocity_covariance[i] for i in (0, 4, 8)])
    # each axis reads its own component, within 5σ of its own stated 1σ (and each 1σ is the axis's own)
    assert all(abs(r - t) < 5 * s for r, t, s in zip(got, rates, sd, strict=True)), (got, sd)
    assert len(set(sd)) == 3 and all(0 < s < 0.1 for s in sd)
    assert [last.angular_velocity_covariance[i] for i in (1, 2, 3, 5, 6, 7)] == [0.0] * 6  # independent axes
    assert [stamp_of(m) for m in g.imu[:3]] == [1_999_000, 3_999_000, 5_999_000]  # 500 Hz, the last state's t_k
    values = {kv.key: kv.value for kv in report.values}
    assert report.level == DiagnosticStatus.OK and values["truth_received"] == "1"
    assert {"omega_x_rad_s", "stddev_y_rad_s", "behind_s", "real_time_factor"} <= set(values)


@pytest.mark.ros
def test_on_wall_time_it_publishes_at_its_rate_stamped_with_the_clock(gyro):
    g = gyro({"imu.rate": 400.0, "imu.frame_id": "gyro_z"})
    try:
        diagnostics: list[DiagnosticArray] = []
        g.probe.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
        assert g.spin(30.0, lambda: len(g.imu) >= 800), f"{len(g.imu)} imu messages"  # 2 s at 400 Hz
        received = time.time_ns()
    finally:
        g.close()
    stamps = np.array([stamp_of(m) for m in g.imu])
    assert set(np.diff(stamps)) == {2_500_000}  # every 2.5 ms of the clock, none skipped
    assert abs(received - stamps[-1]) < 0.5e9  # wall time, not sim time from 0
    assert g.imu[0].header.frame_id == "gyro_z"
    assert any(s.name == "gyro_loop: gyro_node" and s.level == DiagnosticStatus.OK
               for d in diagnostics for s in d.status)


@pytest.mark.ros
def test_a_gyro_that_cannot_keep_up_says_so_once_and_skips_nothing(gyro, capfd):
    """A triad of least squares at 300 K (~4 µs of compute a 1 µs period) on wall time: it falls behind."""
    g = gyro({**LEAST_SQUARES, "gyro.axes": ["x", "y", "z"]})
    try:
        assert g.spin(30.0, lambda: g.node.behind_s > 0.2), g.node.behind_s
        report = g.node.report().status[0]
        g.spin(1.0)
    finally:
        g.close()
    err = capfd.readouterr().err
    assert err.count("cannot keep up with the clock") == 1, err  # said once
    assert report.level == DiagnosticStatus.WARN and "behind the clock" in report.message
    values = {kv.key: kv.value for kv in report.values}
    assert float(values["behind_s"]) > 0.2 and float(values["capacity"]) < 1.0
    stamps = np.array([stamp_of(m) for m in g.imu])
    assert len(stamps) > 10 and set(np.diff(stamps)) == {1_000_000}  # late, but every sample, 1 ms apart


@pytest.mark.ros
def test_it_ends_by_itself_after_gyro_duration_of_its_clock(gyro):
    g = gyro({"use_sim_time": True, "gyro.duration": 0.01})
    clock = g.probe.create_publisher(Clock, "/clock", TRUTH_QOS)
    try:
        assert g.spin(10.0, lambda: clock.get_subscription_count() >= 1)
        publish_clock(clock, (0, 40))
        assert g.spin(20.0, lambda: g.node.finished.done())
        assert g.spin(5.0, lambda: len(g.imu) >= 10)
    finally:
        g.close()
    assert g.node.exit_code() == 0 and g.node.gyro.k == 10_000 and len(g.imu) == 10


def values(**overrides):
    return SCHEMA.resolve(overrides.items(), SCHEMA.load_files(CONFIG))


def test_the_z_axis_of_a_triad_is_the_one_axis_gyro_and_x_y_are_their_own_devices():
    base = {"noise.temperature": 300.0, "disturbance.noise_std": 0.0, "gyro.tolerance": 0.05}
    one = LiveGyro(values(**base))
    three = LiveGyro(values(**base, **{"gyro.axes": ["x", "y", "z"]}))
    try:
        _, z, _ = one.advance_to(20_000)
        _, xyz, _ = three.advance_to(20_000)
    finally:
        one.close()
        three.close()
    assert np.array_equal(xyz[2], z[0])  # z keeps disturbance.seed: its seed, noise and tolerance draw
    assert not np.array_equal(xyz[0], xyz[2]) and not np.array_equal(xyz[1], xyz[2])
    assert len({axis_seed(0, a) for a in "xyz"}) == 3
    plants = [c.plant.stiffness[0, 0] for c in three.cfgs]
    assert len(set(plants)) == 3  # each its own tolerance draw


def test_blocks_of_any_size_give_the_same_samples_as_one_run():
    cfg_values = values(**{"disturbance.noise_std": 1.0, "gyro.truth_topic": "t"})
    whole, pieces = LiveGyro(cfg_values), LiveGyro(cfg_values)
    try:
        for g in (whole, pieces):
            for stamp, vector in truth_samples(10, 3_000_000):
                g.add_truth(stamp, vector)
        a = whole.advance_to(30_000)
        parts = [pieces.advance_to(k) for k in (999, 1_000, 7_777, 12_000, 30_000)]
    finally:
        whole.close()
        pieces.close()
    for i in range(3):
        assert np.array_equal(a[i], np.concatenate([p[i] for p in parts], axis=-1))


def test_a_late_sample_acts_from_the_next_period_and_an_older_one_is_dropped():
    g = LiveGyro(values(**{"gyro.truth_topic": "t"}))
    try:
        g.advance_to(2_000)
        g.add_truth(500_000, (0.0, 0.0, 20.0))   # period 500: run already
        g.add_truth(400_000, (0.0, 0.0, 30.0))   # older than the one before: superseded
        assert g.truth is not None
        assert (g.truth.received, g.truth.late, g.truth.superseded) == (1, 1, 1)
        assert np.array_equal(g.truth.rates(2_000, 2_003), np.full((1, 3), 20.0 / 1000.0))
    finally:
        g.close()


def test_a_sample_that_is_not_finite_or_far_ahead_is_refused_not_run():
    g = LiveGyro(values(**{"gyro.truth_topic": "t"}))
    try:
        g.add_truth(0, (0.0, 0.0, 20.0))
        g.add_truth(1_000, (0.0, 0.0, math.nan))   # would diverge the plant
        g.add_truth(10**15, (0.0, 0.0, 30.0))      # 11.6 days ahead: would supersede every later sample
        g.add_truth(2_000, (0.0, 0.0, 25.0))
        assert g.truth is not None and (g.truth.received, g.truth.rejected) == (2, 2)
        _, rates, _ = g.advance_to(3_000)
        assert np.isfinite(rates).all() and g.divergence() == ""
    finally:
        g.close()


@pytest.mark.ros
def test_a_truth_topic_that_is_no_topic_name_is_one_parameter_error(gyro):
    with pytest.raises(ParameterError, match=r"parameter 'gyro.truth_topic' = 'bad topic!'"):
        gyro({"gyro.truth_topic": "bad topic!"})


@pytest.mark.parametrize(("overrides", "message"), [
    ({"gyro.axes": ["z", "z"]}, "parameter 'gyro.axes' = ['z', 'z']; allowed: a non-empty subset"),
    ({"gyro.axes": ["w"]}, "parameter 'gyro.axes' = ['w']"),
    ({"law": "dull"}, "has no estimator, so no rate output"),
    ({"imu.rate": 0.0}, "turns the gyro's output off"),
    ({"gyro.duration": 1e300}, "parameter 'gyro.duration' = 1e+300 is out of range"),  # was a traceback
    ({"gyro.tolerance": math.nan}, "parameter 'gyro.tolerance' = nan is not finite"),
    ({"gyro.tolerance": -0.1}, "parameter 'gyro.tolerance' = -0.1 is out of range"),
    ({"gyro.tolerance": 1e300}, "parameter 'gyro.tolerance' = 1e+300 is out of range"),
    ({"gyro.duration": -1.0}, "parameter 'gyro.duration' = -1.0 is out of range"),
    ({"gyro.duration": math.nan}, "parameter 'gyro.duration' = nan is not finite"),
    ({"gyro.truth_type": "twist"}, "parameter 'gyro.truth_type' = 'twist' is not allowed"),
])
def test_a_gyro_that_cannot_give_a_rate_is_refused_in_one_line(overrides, message):
    with pytest.raises(ParameterError, match=None) as exc:
        LiveGyro(values(**overrides))  # SCHEMA.resolve refuses the bad numbers before
    assert message in str(exc.value)


@pytest.mark.parametrize(("text", "message"), [
    ("t_s,omega_z_rad_s\n0.001,1.0\n0.0005,2.0\n", "line 3: t_s = 0.0005 is before the line above"),
    ("t_s,omega_z_rad_s\n0.001;1.0\n", "line 2 is not 't_s,omega_z_rad_s'"),
    ("0.0,nan\n", "line 1: '0.0,nan'; allowed: finite numbers"),
])
def test_gyro_simulate_refuses_bad_rate_samples_in_one_line(tmp_path, capfd, text, message):
    path = tmp_path / "rate.csv"
    path.write_text(text)
    assert simulate_tool.main([str(CONFIG), "--rate-in", str(path), "--horizon", "1.0", "--quiet"]) == 2
    err = capfd.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["fifo", "huge", "directory"])
def test_gyro_simulate_rate_in_never_waits_on_or_swallows_what_is_no_rate_file(tmp_path, capfd, kind):
    import os

    path = tmp_path / "rate.csv"
    if kind == "fifo":
        os.mkfifo(path)  # opened for reading it would wait for a writer forever
    elif kind == "huge":
        with open(path, "wb") as f:
            f.truncate(300 << 20)  # sparse: 300 MiB of size, no disk
    else:
        path.mkdir()
    assert simulate_tool.main([str(CONFIG), "--rate-in", str(path), "--horizon", "1.0", "--quiet"]) == 2
    err = capfd.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"--rate-in {path}" in err, err


@pytest.mark.ros
def test_its_bag_of_imu_analyses_with_gyro_analyze(gyro, tmp_path, capfd, mplcleanup):
    """gyro.bag holds every 'imu' message it sent; gyro_analyze gives each sensed axis's Allan deviation."""
    from gyro_sim.tools import analyze as analyze_tool

    bag = tmp_path / "imu_bag"
    g = gyro({"use_sim_time": True, "gyro.axes": ["x", "z"], "gyro.bag": str(bag), "noise.temperature": 300.0,
              "disturbance.noise_std": 0.0, "law": "ftr", "estimator.method": "demodulator",
              "estimator.output_time": 1.0})
    clock = g.probe.create_publisher(Clock, "/clock", TRUTH_QOS)
    try:
        assert g.spin(10.0, lambda: clock.get_subscription_count() >= 1)
        publish_clock(clock, range(0, 701, 10))  # 0.7 s: past the lock (0.1 s) and 20 x 20 output memories
        assert g.spin(60.0, lambda: len(g.imu) >= 700), f"{len(g.imu)} imu messages"
    finally:
        g.close()
    assert (bag / "metadata.yaml").is_file()
    capfd.readouterr()
    assert analyze_tool.main([str(bag), "--out", str(tmp_path / "report")]) == 0
    out = capfd.readouterr().out
    assert "the 'imu' stream alone" in out and "axes ['x', 'z']" in out and "700 messages" in out
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert set(metrics["axes"]) == {"x", "z"} and metrics["rate_hz"] == pytest.approx(1000.0, rel=1e-9)
    for axis in ("x", "z"):  # FTR at 300 K: an ARW at its limit (efficiency 0.94 over 1,000 s; here 0.6 s of data)
        arw = metrics["axes"][axis]["arw_deg_sqrt_h"]
        assert 0.7 * metrics["arw_limit_deg_sqrt_h"] < arw < 2.0 * metrics["arw_limit_deg_sqrt_h"], (axis, arw)
        a = metrics["axes"][axis]  # past the start-up its scatter is the 1σ it states (FTR's is calibrated)
        assert 0.7 < a["scatter_rad_s"] / a["stated_stddev_rad_s"] < 1.3, a
    assert metrics["axes"]["x"]["arw_deg_sqrt_h"] != metrics["axes"]["z"]["arw_deg_sqrt_h"]  # two devices
    assert (tmp_path / "report" / "allan.png").stat().st_size > 10_000


@pytest.mark.ros
def test_a_bag_that_exists_is_refused_and_parameters_do_not_change_under_way(gyro, tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep.txt").write_text("mine")
    with pytest.raises(ParameterError, match="parameter 'gyro.bag'"):
        gyro({"gyro.bag": str(tmp_path / "taken")})
    assert (tmp_path / "taken" / "keep.txt").read_text() == "mine"
    (tmp_path / "recorded").mkdir()  # a bag (its metadata.yaml): a new bag inside it is refused
    (tmp_path / "recorded" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    with pytest.raises(ParameterError, match="lies inside the bag"):
        gyro({"gyro.bag": str(tmp_path / "recorded" / "imu")})
    assert sorted(p.name for p in (tmp_path / "recorded").iterdir()) == ["metadata.yaml"]
    g = gyro({"use_sim_time": True})
    result = g.node.set_parameters([Parameter("adaptation.gamma_d", value=5.0)])[0]
    assert not result.successful and "takes its parameters at start" in result.reason
    assert g.node.get_parameter("adaptation.gamma_d").value == 100.0


def test_a_ros_argument_rcl_cannot_parse_is_one_line_and_exit_2(capfd):
    from gyro_sim.gyro_node import main

    assert main(["gyro_node", "--ros-args", "-p", "gyro.axes:=[x, y, z]"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("[gyro_node] error: ") and len(err.strip().splitlines()) == 1
    assert "quote a string: ['x', 'y', 'z']" in err
