"""Base of the lockstep nodes: parameters from the schema, the latched run_parameters, message checks.

The watchdog (``watchdog``) and the process around a node (``runtime``) are their own modules.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import yaml
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from std_msgs.msg import String

from gyro_sim.core.parameters import ParameterError, Value, as_float
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError
from gyro_sim.ros.diagnostics import Diagnostics
from gyro_sim.ros.parameters import ParameterChanges, declare_parameters
from gyro_sim.ros.qos import LOOP_QOS, STOP_QOS
from gyro_sim.ros.runtime import STOP_REQUESTED, ProcessNode, command_line_parameters
from gyro_sim.ros.topics import PARAMETER_CHANGES, PARAMETERS, STOP, parameter_change_text, run_parameters_text
from gyro_sim.ros.watchdog import Watchdog, WatchedTopic


class StepCodec(Protocol):
    """What ``LoopNode.decode_step`` needs of a codec."""

    def decode(self, raw: bytes) -> tuple[int, tuple[float, ...]]:
        """(stamp [ns], the message's doubles)."""


class Rejected(Exception):
    """An incoming loop message a node does not accept; ``kind`` says why (counted per kind)."""

    def __init__(self, kind: str, detail: str) -> None:
        """Say why (``kind``, counted) and about what (``detail``, logged once)."""
        super().__init__(f"{kind} ({detail})")
        self.kind, self.detail = kind, detail


class LoopNode(ProcessNode):
    """Base of the loop's nodes: validated parameters, watchdog, message checks.

    Subclasses set ``group`` and ``node_name``, override ``watched`` to name the
    peers' topics they wait on, and call ``watchdog.progressed`` on every advance.
    """

    group = ""
    started = True
    """False while a node waits for its peers before step 0 (the startup timeout applies)."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; raises ParameterError before any step on a bad value."""
        super().__init__(**kwargs)
        self._created = time.monotonic()
        self.values: dict[str, Value] = declare_parameters(self, SCHEMA, self.group)
        self.cfg = LoopConfig.from_values(self.values)
        self._changes = ParameterChanges(self, SCHEMA)
        self._params_pub = self.create_publisher(String, PARAMETERS, LOOP_QOS)
        own = {s.name: self.values[s.name] for s in SCHEMA.for_group(self.group)}
        self._params_pub.publish(String(data=run_parameters_text(self.get_fully_qualified_name(), own)))
        self.rejected: dict[str, int] = {}
        """Rejected incoming messages, by kind ("'state': non-finite values", …)."""
        self._stop_pub = self.create_publisher(String, STOP, STOP_QOS)
        self._changes_pub = self.create_publisher(String, PARAMETER_CHANGES, LOOP_QOS)
        self.create_subscription(String, STOP, self._on_stop, STOP_QOS)
        self.guarded: list[Subscription] = []
        """Subscriptions to loop topics made with ``loop_subscription``."""
        self.watchdog = Watchdog(self, self.watched())
        self.diagnostics = Diagnostics(self, self.diagnostic_values)

    def watched(self) -> tuple[WatchedTopic, ...]:
        """The peers' topics this node waits on (reported on a timeout); none by default."""
        return ()

    def unapplied_overrides(self, args: Sequence[str]) -> list[str]:
        """A ``-p`` whose value the node does not have: a node-specific params-file entry beat it.

        rcl applies a node's own block (``plant_node:``) over ``-p``, and ``-p`` over a ``/**`` block
        loaded before it; so a ``-p`` can be lost without a word. Say so, once per name, at start-up.
        """
        own = {s.name for s in SCHEMA.for_group(self.group)}
        lines = []
        for name, text in command_line_parameters(args):
            if name not in own:
                continue
            try:
                wanted = SCHEMA.resolve([(name, yaml.safe_load(text))])[name]
            except (ParameterError, yaml.YAMLError):
                continue  # a bad -p value fails with its own message
            if wanted != self.values[name]:
                lines.append(f"-p {name}:={text} did not take effect: {name} = {self.values[name]!r} comes from a "
                             f"params file ('{self.get_name()}:' blocks beat -p in rcl, and so does a '/**' block "
                             "given after the -p); put the value in a '/**' block before the -p, as "
                             "config/abc.yaml does, or in a params file given last")
        return lines

    def announce_stop(self, why: str) -> None:
        """Tell the peers that this node stops before the end (they stop within a second, exit 1)."""
        self._stop_pub.publish(String(data=f"{self.get_fully_qualified_name()}: {why}"))
        self._stop_pub.wait_for_all_acked(Duration(seconds=1.0))

    def _on_stop(self, msg: String) -> None:
        sender, _, why = msg.data.partition(": ")
        if sender == self.get_fully_qualified_name() or self.finished.done() or STOP_REQUESTED.is_set():
            return  # our own, too late, or this process is being stopped by a signal as well
        self.fail(f"peer {sender} stopped ({why}) before the end of the run; stopping too", cause=False)

    @property
    def progress_step(self) -> int:
        """The step the node is at, for ``/diagnostics`` (-1 if it has none)."""
        return -1

    def diagnostic_values(self) -> dict[str, str]:
        """Key-values of this node's ``/diagnostics`` status (its step; subclasses add theirs)."""
        return {"step": str(self.progress_step), "steps": str(self.cfg.steps)}

    def describe(self) -> str:
        """A few words on this node's part of the run (its law, estimator, …)."""
        return self.group

    def startup_line(self) -> str:
        """``40000 steps of dt = 0.001 (law abc); waiting for …; start-up timeout 30 s``."""
        cfg = self.cfg
        timeout = as_float(self.values["lockstep.startup_timeout"])
        return (f"{cfg.steps} steps of dt = {cfg.dt:g} ({self.describe()}); waiting for "
                f"{self.watchdog.waiting_for()}; start-up timeout {timeout:g} s")

    def summary_line(self) -> str:
        """``done: 40000 steps in 12.3 s (3252 steps/s)``, timed from the node's creation."""
        wall = time.monotonic() - self._created
        return f"done: {self.cfg.steps} steps in {wall:.2f} s ({self.cfg.steps / wall:.0f} steps/s incl. start-up)"

    def loop_subscription(self, msg_class: type, topic: str, callback: Callable[[Any], None],
                          qos: QoSProfile = LOOP_QOS, raw: bool = True,
                          on_foreign: Callable[[Any], None] | None = None) -> Subscription:
        """Subscribe to a topic that has exactly one publisher in the loop (its peer).

        rclpy does not tell which writer sent a message, so a node cannot ignore a foreign one;
        it can tell that a second writer has matched. Before each message is used the count is
        checked (~0.3 µs through the C++ handle; ``Subscription.get_publisher_count`` costs ~2 µs
        more): with two writers the node stops, naming them, so no foreign message ever changes a
        run without the run failing. The watchdog checks the same on its steady timer, so a second
        publisher is reported before the first step too. With ``on_foreign`` (the recorder) a message
        that arrives while there are two goes there instead, and the node does not stop.
        """
        publishers: list[Callable[[], int]] = []

        def on_message(msg: Any) -> None:
            if publishers[0]() > 1:
                if on_foreign is None:
                    self.intruded(topic)
                else:
                    on_foreign(msg)
                return
            callback(msg)

        sub = self.create_subscription(msg_class, topic, on_message, qos, raw=raw)
        publishers.append(sub.handle.get_publisher_count)
        self.guarded.append(sub)
        return sub

    def intruded(self, topic: str) -> None:
        """A second publisher on a loop topic: stop with their names (the graph may lag discovery by ~0.1 s)."""
        if self.finished.done():
            return
        deadline = time.monotonic() + 1.0
        names = self.publisher_nodes(topic)
        while (len(names) < 2 or any("_UNKNOWN_" in n for n in names)) and time.monotonic() < deadline:
            time.sleep(0.02)
            names = self.publisher_nodes(topic)
        self.fail(f"a second publisher on '{self.resolve_topic_name(topic)}': {', '.join(names) or 'not yet named'}; "
                  "a loop topic has one (its peer), and a message from another could change the run, so it stops "
                  "here (see the README, 'Foreign nodes'; a node killed in the last ~20 s lingers in the graph "
                  "until its lease ends: wait, or use another ROS_DOMAIN_ID)")

    def decode_step(self, codec: StepCodec, raw: bytes, first: int, last: int) -> tuple[int, tuple[float, ...]]:
        """Decode a loop message that must belong to a step k in [first, last], with finite values.

        Returns:
            (k, the message's doubles).

        Raises:
            Rejected: wrong layout, a stamp off the run's grid, stale (k < first) or
                future (k > last), or non-finite values.
        """
        try:
            stamp, values = codec.decode(raw)
        except CdrError as exc:
            raise Rejected("wrong layout", str(exc)) from None
        k, rest = divmod(stamp, self.cfg.dt_ns)
        if rest or not 0 <= k < self.cfg.steps:
            raise Rejected("stamp off the run's grid", f"{stamp} ns")
        if not first <= k <= last:
            raise Rejected("stale stamp" if k < first else "future stamp", f"step {k} while step {first} is due")
        if not all(map(math.isfinite, values)):
            raise Rejected("non-finite values", f"step {k}: {list(values)}")
        return k, values

    def reject(self, topic: str, kind: str, detail: str) -> None:
        """Count a rejected message; log the first of each kind (the loop does not advance on it)."""
        key = f"'{topic}': {kind}"
        n = self.rejected.get(key, 0)
        self.rejected[key] = n + 1
        if n == 0:
            self.logger.warning(f"rejected a message on {key} ({detail}); "
                                      f"further ones of this kind are only counted")

    def peers_report(self) -> str:
        """Node-specific additions to the timeout message (none by default)."""
        return ""

    def publisher_nodes(self, topic: str) -> list[str]:
        """Fully qualified names of the nodes publishing ``topic`` now."""
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_publishers_info_by_topic(self.resolve_topic_name(topic)))

    def subscriber_nodes(self, topic: str) -> list[str]:
        """Fully qualified names of the nodes subscribed to ``topic`` now."""
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic)))

    def apply_pending(self, k: int) -> bool:
        """Apply accepted run-time parameter changes before step k; True if any."""
        changes = self._changes.take()
        if not changes:
            return False
        for name, value in changes.items():
            self.logger.info(f"parameter '{name}' = {value!r} takes effect at step {k}")
        self._changes_pub.publish(String(data=parameter_change_text(self.get_fully_qualified_name(), k, changes)))
        self.values.update(changes)
        self.cfg = LoopConfig.from_values(self.values)
        return True
