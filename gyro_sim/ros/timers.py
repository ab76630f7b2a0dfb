"""Wall-clock timers that sim time cannot stop."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.timer import Timer


def steady_timer(node: Node, period: float, callback: Callable[[], None]) -> Timer:
    """A timer on wall time whatever ``use_sim_time`` says.

    A timer on the node's clock stops when ``/clock`` stops if ``use_sim_time`` is true. Without
    sim time the node's clock is wall time already, and ``use_sim_time`` cannot be switched on at
    run time (``ParameterChanges`` refuses it), so that timer is kept: rclpy's EventsExecutor runs a
    steady-clock timer at a cost of ~40 % of the one-process graph's rate (8,600 → 5,000 steps/s,
    measured side by side). With ``use_sim_time`` set at start-up the timer is on the steady clock.
    """
    if node.get_parameter("use_sim_time").value:
        return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return node.create_timer(period, callback)
