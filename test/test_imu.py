"""The gyroscope as a ROS rate sensor: sensor_msgs/Imu on 'imu', read by foreign code."""

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from gyro_controller.controller_node import ControllerNode
from gyro_estimator.estimator_node import EstimatorNode
from gyro_sim.graph import node_graph, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.plant_node import PlantNode
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import spin_until_finished

pytestmark = pytest.mark.ros  # every test here starts DDS participants

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
LS = {"horizon": 1.5, "disturbance.noise_std": 1.0, "estimator.method": "least_squares",
      "correction.gamma": [100.0, 100.0, 100.0]}


def expected(cfg, k):
    """Least squares' rate output [rad/s] after the data through x_k and its variance, from the pure loop."""
    output = simulate(cfg).rate_output
    omega0 = cfg.physical.omega0
    return output[k, 0] * omega0, (output[k, 1] * omega0) ** 2


def test_a_plain_rclpy_subscriber_reads_the_rate_with_its_variance():
    cfg = LoopConfig.from_files(CONFIG, overrides=LS)
    params = [Parameter(k, value=v) for k, v in LS.items()]
    est = [*params, Parameter("imu.rate", value=100000.0), Parameter("imu.frame_id", value="test_gyro")]
    got: list[Imu] = []
    factories = [
        lambda c: EstimatorNode(context=c, cli_args=["--ros-args", "--params-file", str(CONFIG)],
                                parameter_overrides=est),
        lambda c: ControllerNode(context=c, cli_args=["--ros-args", "--params-file", str(CONFIG)],
                                 parameter_overrides=params),
        lambda c: PlantNode(context=c, cli_args=["--ros-args", "--params-file", str(CONFIG)],
                            parameter_overrides=params),
    ]
    with node_graph(factories) as (executor, nodes):
        listener = rclpy.create_node("foreign_listener", context=nodes[0].context)
        try:
            listener.create_subscription(Imu, "imu", got.append, LOOP_QOS)
            executor.add_node(listener)
            spin_until_finished(executor, nodes)
            deadline = time.monotonic() + 5.0  # the last messages may still be in flight
            while len(got) < cfg.steps // 10 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
        finally:
            executor.remove_node(listener)
            listener.destroy_node()
    assert [n.exit_code() for n in nodes] == [0, 0, 0]
    assert len(got) == cfg.steps // 10
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    assert stamps == [k * cfg.dt_ns for k in range(9, cfg.steps, 10)]  # 100 kHz of physical time: every 10 µs
    assert stamps[1] - stamps[0] == 10_000
    last = got[-1]
    rate, variance = expected(cfg, cfg.steps - 1)
    assert last.header.frame_id == "test_gyro"
    assert last.angular_velocity.z == rate and last.angular_velocity.x == 0.0
    assert last.angular_velocity_covariance[8] == variance > 0
    assert last.angular_velocity_covariance[0] == last.angular_velocity_covariance[4] == 1e6
    assert last.orientation_covariance[0] == -1.0
    acc = last.linear_acceleration
    assert (acc.x, acc.y, acc.z) == (0.0, 0.0, 0.0)
    # REP 145: no estimate of the acceleration → element 0 of its covariance −1 (it was 1e6, issue 35)
    assert last.linear_acceleration_covariance[0] == -1.0 and not any(last.linear_acceleration_covariance[1:])
    assert abs(rate - 10.0) < 10 * np.sqrt(variance)


def test_the_bag_holds_imu_and_the_mcap_ros2_decoder_reads_it(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "bag"
    run = run_graph([CONFIG], overrides={**LS, "imu.rate": 40000.0}, bag=bag)
    [path] = bag.glob("*.mcap")
    with open(path, "rb") as f:
        imu = [msg for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages() if channel.topic == "/imu"]  # absolute, as rosbag2 records it
    assert len(imu) == run.cfg.steps // 25 and imu[0].header.frame_id == "imu_link"
    rate, variance = expected(run.cfg, run.cfg.steps - 1)
    assert imu[-1].angular_velocity.z == rate and imu[-1].angular_velocity_covariance[8] == variance


def test_the_gradient_law_publishes_its_interval_mean_with_the_stated_variance(tmp_path):
    """The gradient law's 'imu': its Ω̂_z averaged over each interval, with the stated variance.

    Ω̂_z carries the drive's ripple, so 'imu' averages it (10 kHz: 100 periods); the law gives no 1σ,
    so it states `imu.rate_variance`.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "bag"
    overrides = {"horizon": 0.5, "imu.rate": 10000.0, "imu.rate_variance": 4.0e6}
    run = run_graph([CONFIG], overrides=overrides, bag=bag)
    assert set(run.exit_codes.values()) == {0}
    [path] = bag.glob("*.mcap")
    with open(path, "rb") as f:
        imu = [msg for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages() if channel.topic == "/imu"]
    cfg = LoopConfig.from_files(CONFIG, overrides=overrides)
    output = simulate(cfg).rate_output
    means = []
    for start in range(0, cfg.steps, 100):
        total = 0.0
        for rate in output[start:start + 100, 0]:  # in step order, as the node sums
            total += float(rate)
        means.append(total / 100 * cfg.physical.omega0)
    assert [m.angular_velocity.z for m in imu] == means and len(means) == 5
    assert {m.angular_velocity_covariance[8] for m in imu} == {4.0e6}
    assert [m.header.stamp.nanosec for m in imu] == [(k + 1) * 100_000 - 1_000 for k in range(5)]
