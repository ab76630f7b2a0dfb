"""Wall-clock timers that sim time cannot stop."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.timer import Timer


def steady_timer(node: Node, period: float, callback: Callable[[], None]) -> Timer:
    """A timer on the steady clock.

    ``use_sim_time`` (at start or set over the parameter service) cannot stop it when ``/clock``
    stops, as it would stop a timer on the node's clock.
    """
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
