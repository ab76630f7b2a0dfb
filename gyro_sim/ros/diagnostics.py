"""``/diagnostics`` of every loop node: one ``DiagnosticStatus`` a second, as rqt_robot_monitor reads them.

Levels (thresholds):
- ERROR: the node failed (its reason is the message);
- STALE: started and not finished, and no step for ``STALE_AFTER`` s of wall time;
- WARN: a message was rejected, messages of another run were ignored, or the recorder lags more than
  ``BACKLOG_WARN`` steps behind the plant;
- OK otherwise (also while waiting for the peers before step 0: the message says for what).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.publisher import Publisher

from gyro_sim.core.parameters import RECORDER_WINDOW
from gyro_sim.ros.qos import STOP_QOS
from gyro_sim.ros.run_guard import RunGuard
from gyro_sim.ros.runtime import ProcessNode
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.watchdog import Watchdog


class Diagnosed(Protocol):
    """What the report reads of a loop node, beyond a ``ProcessNode``'s."""

    @property
    def started(self) -> bool:
        """False while the node waits for its peers before step 0."""

    @property
    def progress_step(self) -> int:
        """The step the node is at."""

    @property
    def watchdog(self) -> Watchdog:
        """What the node waits for."""

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected messages by kind."""

    @property
    def guard(self) -> RunGuard:
        """The run id, the messages of other runs ignored, the peers."""

DIAGNOSTICS = "/diagnostics"
PERIOD = 1.0
"""Wall time between two reports [s]."""
STALE_AFTER = 2.0
BACKLOG_WARN = 32
"""Steps the plant may run ahead of the recorder's confirmation before WARN (the window is ``RECORDER_WINDOW``)."""


class Diagnostics:
    """Publishes the node's health on ``/diagnostics`` every ``PERIOD`` s (wall time).

    Args:
        node: The loop node, whose publisher and timer these are.
        status: What the report reads of it (the same node, as ``Diagnosed``).
        values: Extra key-values of the node (its step, backlog, Ω̂ 1σ …), called at each report.
    """

    def __init__(self, node: ProcessNode, status: Diagnosed, values: Callable[[], dict[str, str]]) -> None:
        self._node, self._status = node, status
        self._values = values
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STOP_QOS)
        self._last_step, self._last_at, self._changed_at = -1, time.monotonic(), time.monotonic()
        self.level = DiagnosticStatus.OK
        self._timer = steady_timer(node, PERIOD, self.report)

    def report(self) -> DiagnosticArray:
        """Publish (and return) the current status."""
        node, status = self._node, self._status
        now = time.monotonic()
        values = self._values()
        step = status.progress_step
        rate = (step - self._last_step) / (now - self._last_at) if self._last_step >= 0 else 0.0
        if step != self._last_step:
            self._changed_at = now
        self._last_step, self._last_at = step, now
        level = DiagnosticStatus.OK
        message = "running" if status.started else f"waiting for {status.watchdog.waiting_for()}"
        rejected = sum(status.rejected.values())
        guard = status.guard
        foreign = sum(guard.foreign.values())
        backlog = int(values.get("recorder_backlog", "0"))
        if node.finished.done():
            failed = node.exit_code() != 0
            level = DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK
            message = node.failure or ("failed" if failed else "run complete")
        elif status.started and now - self._changed_at > STALE_AFTER:
            level, message = DiagnosticStatus.STALE, f"no step for {now - self._changed_at:.0f} s"
        elif rejected or foreign or backlog > BACKLOG_WARN:
            level = DiagnosticStatus.WARN
            message = (f"{rejected} rejected messages" if rejected else
                       f"{foreign} messages of other runs ignored" if foreign else
                       f"the recorder lags {backlog} steps (window {RECORDER_WINDOW})")
        self.level = level
        kv = {"steps_per_s": f"{rate:.0f}", **values, "rejected": str(rejected),
              **{f"rejected {kind}": str(n) for kind, n in status.rejected.items()},
              "run": guard.run_id or "",
              **{f"ignored (other runs) '{t}'": str(n) for t, n in guard.foreign.items()},
              "peers": ", ".join(guard.peers())}
        return publish_status(node, self._pub, level, message, kv)


def publish_status(node: Node, publisher: Publisher, level: bytes, message: str,
                   values: dict[str, str]) -> DiagnosticArray:
    """Publish (and return) one node's ``DiagnosticStatus`` named ``gyro_loop: <node>``, stamped now."""
    status = DiagnosticStatus(level=level, name=f"gyro_loop: {node.get_name()}", message=message,
                              hardware_id="gyro_loop", values=[KeyValue(key=k, value=v) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(msg)
    return msg
