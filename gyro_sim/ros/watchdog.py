"""The lockstep watchdog: no progress for a timeout fails the node with a report on its peers.

DDS keeps listing a killed participant for its lease (~20 s), so "listed" does not
mean "alive". On a timeout the watchdog first subscribes afresh to the peers'
transient-local topics for ``PROBE_TIME``: a live writer re-sends its latest
messages, a killed one cannot. The report then names, per watched topic, who
answers, who is listed but silent, who is gone, or that nobody publishes it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from rclpy.subscription import Subscription

from gyro_sim.core.parameters import Value, as_float
from gyro_sim.loop.config import LoopConfig
from gyro_sim.ros.cdr import stamp_ns
from gyro_sim.ros.graph_names import publisher_nodes
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import ProcessNode


class Watched(Protocol):
    """What the watchdog reads of the loop node it watches, beyond a ``ProcessNode``'s."""

    @property
    def started(self) -> bool:
        """False while the node waits for its peers before step 0 (the start-up timeout applies)."""

    @property
    def values(self) -> dict[str, Value]:
        """The node's parameters (the timeouts)."""

    @property
    def cfg(self) -> LoopConfig:
        """The run's configuration (its period, for the stamps)."""

    def peers_report(self) -> str:
        """Node-specific additions to a timeout's line."""


@dataclass(frozen=True)
class WatchedTopic:
    """A peer's topic the lockstep waits on.

    Attributes:
        topic: Topic name.
        msg_class: Its rclpy message class.
        peer: Who publishes it, for messages ("the controller").
        required: True if the run cannot start without a publisher.
    """

    topic: str
    msg_class: type
    peer: str
    required: bool


class Watchdog:
    """Fails ``node`` when its lockstep makes no progress for ``lockstep.timeout`` (or startup_timeout).

    The node calls ``check`` from a wall-clock timer (not sim time: ``timers.steady_timer``).

    Args:
        node: The node that fails, and whose probe subscriptions these are.
        watched: What the watchdog reads of it (the same node, as ``Watched``); its ``started`` flag
            selects the timeout.
        topics: The peers' topics to report on, asked for at the first check (after the node is built).
    """

    PROBE_TIME = 0.5

    def __init__(self, node: ProcessNode, watched: Watched, topics: Callable[[], tuple[WatchedTopic, ...]]) -> None:
        self._node, self._watched = node, watched
        self._topics_of = topics
        self._topics: tuple[WatchedTopic, ...] | None = None
        self._count = 0
        self._seen = -1
        self._last = time.monotonic()
        self._waiting_for: tuple[object, ...] = ("the first message",)
        self._publishers_seen: dict[str, list[str]] | None = None
        self._probe: dict[str, int] | None = None
        self._probe_started = 0.0
        self._probe_subs: list[Subscription] = []

    def progressed(self, *waiting_for: object) -> None:
        """Note that the lockstep advanced and what the node waits for next.

        Args:
            waiting_for: A format string and its arguments, formatted only on a timeout
                (this runs several times a step).
        """
        self._count += 1
        self._waiting_for = waiting_for

    def waiting_for(self) -> str:
        """What the node waits for, formatted."""
        w = self._waiting_for
        return str(w[0]).format(*w[1:]) if len(w) > 1 else str(w[0])

    @property
    def topics(self) -> tuple[WatchedTopic, ...]:
        """The peers' topics the node waits on."""
        if self._topics is None:
            self._topics = self._topics_of()
        return self._topics

    def check(self) -> None:
        """Fail the node if it made no progress for its timeout (after probing its peers)."""
        node, watched = self._node, self._watched
        if node.finished.done():
            return
        now = time.monotonic()
        if self._count != self._seen:
            self._seen, self._last = self._count, now
            if self._publishers_seen is None and watched.started:  # to tell later who is gone
                self._publishers_seen = {t.topic: publisher_nodes(node, t.topic) for t in self.topics}
            return
        started = watched.started
        limit = as_float(watched.values["lockstep.timeout" if started else "lockstep.startup_timeout"])
        if now - self._last <= limit:
            return
        if self._probe is None and started and self.topics:
            self._start_probe(now)
            return
        if self._probe is not None and now - self._probe_started < self.PROBE_TIME:
            return
        kind = "lockstep" if started else "startup"
        node.fail(f"{kind} timeout: no progress for {limit:g} s while waiting for {self.waiting_for()}"
                  f"{self._report()}{watched.peers_report()}", cause=False)

    def _start_probe(self, now: float) -> None:
        probe: dict[str, int] = {}
        self._probe, self._probe_started = probe, now
        dt_ns = self._watched.cfg.dt_ns
        for watched in self.topics:
            def got(raw: bytes, topic: str = watched.topic) -> None:
                probe[topic] = max(stamp_ns(raw) // dt_ns, probe.get(topic, -1))
            self._probe_subs.append(self._node.create_subscription(
                watched.msg_class, watched.topic, got, LOOP_QOS, raw=True))

    def _report(self) -> str:
        """One clause per watched topic.

        Who answers, who is listed but silent, who is gone, or that no node publishes a required topic.
        """
        parts = []
        for t in self.topics:
            now = publisher_nodes(self._node, t.topic)
            before = (self._publishers_seen or {}).get(t.topic, [])
            if self._probe is not None and t.topic in self._probe:
                who = f"{', '.join(now)} answers" if now else "answered, then its publisher left"
                parts.append(f"'{t.topic}': {who}, last at step {self._probe[t.topic]}")
            elif now and self._probe is not None:
                parts.append(f"'{t.topic}': {', '.join(now)} listed but not answering in {self.PROBE_TIME:g} s "
                             f"(killed or hung)")
            elif not now and before:
                parts.append(f"{', '.join(before)} (publisher of '{t.topic}') is gone")
            elif not now and t.required:
                parts.append(f"no node publishes '{t.topic}' ({t.peer})")
        return "".join(f"; {p}" for p in parts)
