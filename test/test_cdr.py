"""The numpy/struct CDR codec against rclpy.serialization."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from gyro_sim.ros.cdr import CdrError, decode_vector3_stamped
from gyro_sim.ros.topics import (
    CLOCK_CODEC,
    CONTROL_CODEC,
    ESTIMATES_CODEC,
    LEGACY_ESTIMATES_CODEC,
    STATE_CODEC,
    run_codecs,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1.7976931348623157e308]


def _values(rng, n):
    v = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    v[rng.integers(0, n)] = SPECIAL[rng.integers(0, len(SPECIAL))]
    return v.tolist()


def _same_bits(a, b):
    return np.array_equal(np.array(a, dtype=float).view(np.uint64), np.array(b, dtype=float).view(np.uint64))


def _significant_equal(codec, ours: bytes, theirs: bytes) -> bool:
    """Equal but for padding; Fast CDR may end in up to 8 bytes of slack we do not write."""
    x, y = np.frombuffer(ours, np.uint8), np.frombuffer(theirs[: len(ours)], np.uint8)
    return 0 <= len(theirs) - len(ours) <= 8 and np.array_equal(x[~codec.padding], y[~codec.padding])


@pytest.mark.parametrize("codec,velocity", [(STATE_CODEC, True), (ESTIMATES_CODEC, True),
                                            (LEGACY_ESTIMATES_CODEC, False)])
def test_joint_state_round_trip_against_rclpy(codec, velocity):
    rng = np.random.default_rng(0)
    n = len(codec.names)
    for _ in range(200):
        stamp = int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
        values = _values(rng, n * (2 if velocity else 1))
        msg = JointState(name=list(codec.names), position=values[:n], velocity=values[n:])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        ours, theirs = codec.encode(stamp, values), serialize_message(msg)
        assert _significant_equal(codec, ours, theirs)
        back = deserialize_message(ours, JointState)
        assert _same_bits(list(back.position) + list(back.velocity), values)
        generic = TYPESTORE.deserialize_cdr(ours, codec.msgtype)  # rosbags accepts our bytes
        assert _same_bits(list(generic.position) + list(generic.velocity), values)
        got_stamp, got = codec.decode(theirs)
        assert got_stamp == stamp and _same_bits(got, values)
        stamps, batch = codec.decode_many([theirs, ours])
        assert list(stamps) == [stamp, stamp] and _same_bits(batch[1], values)


def test_wrench_and_clock_round_trip_against_rclpy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        stamp = int(rng.integers(0, 2**62 // 4))
        f = _values(rng, 6)
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z,
         msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) = f
        ours = CONTROL_CODEC.encode(stamp, f[:3], f[3:])
        assert _significant_equal(CONTROL_CODEC, ours, serialize_message(msg))
        assert _same_bits(TYPESTORE.deserialize_cdr(ours, CONTROL_CODEC.msgtype).wrench.force.x, f[0])
        got_stamp, got = CONTROL_CODEC.decode(serialize_message(msg))
        assert got_stamp == stamp and _same_bits(got, f)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
        assert CLOCK_CODEC.encode(stamp) == serialize_message(clock)
        assert CLOCK_CODEC.decode(serialize_message(clock)) == stamp


def test_the_applied_rate_round_trips_against_rclpy():
    codec = run_codecs("3f2a").rate_applied
    rng = np.random.default_rng(2)
    for _ in range(200):
        stamp, v = int(rng.integers(0, 2**62 // 4)), _values(rng, 3)
        msg = Vector3Stamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.header.frame_id = "3f2a"
        msg.vector.x, msg.vector.y, msg.vector.z = v
        ours = codec.encode(stamp, v)
        assert _significant_equal(codec, ours, serialize_message(msg))
        got_stamp, got = decode_vector3_stamped(ours)
        assert got_stamp == stamp and _same_bits(got, v)


def test_decode_rejects_other_layouts():
    other = JointState(name=["x", "z"], position=[1.0, 2.0], velocity=[0.0, 0.0])
    with pytest.raises(CdrError, match="names"):
        STATE_CODEC.decode(serialize_message(other))
    short = JointState(name=["x", "y"], position=[1.0, 2.0])
    with pytest.raises(CdrError):
        STATE_CODEC.decode(serialize_message(short))
    with pytest.raises(CdrError):
        STATE_CODEC.decode_many([serialize_message(other)])
    with pytest.raises(CdrError):
        CONTROL_CODEC.decode(b"\x00\x01\x00\x00" + b"\x00" * 8)
