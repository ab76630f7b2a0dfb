"""How the loop's topics are declared in a bag: the type store and the offered QoS (no rclpy)."""

from __future__ import annotations

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_typestore

from gyro_sim.ros.topics import PARAMETERS_TYPE

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""The message definitions of ROS 2 Jazzy, as rosbags knows them."""


def offered_qos(depth: int) -> Qos:
    """The loop's QoS as rosbag2 writes a publisher's offered profile (reliable, transient local)."""
    infinite = QosTime(2147483647, 4294967295)  # rmw's "infinite", as rosbag2 records it
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, infinite,
               infinite, QosLiveliness.AUTOMATIC, infinite, False)


def encode_string(text: str) -> bytes:
    """The CDR bytes of a std_msgs/msg/String."""
    string = TYPESTORE.types[PARAMETERS_TYPE]
    raw: bytes = bytes(TYPESTORE.serialize_cdr(string(data=text), PARAMETERS_TYPE))
    return raw
