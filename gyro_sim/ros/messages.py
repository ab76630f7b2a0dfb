"""Message classes of the loop's topics, by ROS type name."""

from __future__ import annotations

import importlib


def message_class(msgtype: str) -> type:
    """Return the rclpy message class of e.g. ``sensor_msgs/msg/JointState``."""
    package, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{package}.msg"), name)
    return cls
