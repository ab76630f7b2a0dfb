"""The run a node takes part in, and its loop topics' defence against other runs and second publishers.

rclpy 7.1.6 does not say which writer sent a message (no GID in the message info), so the messages
say it: attributed topics carry the run id as ``header.frame_id``, and a message of another run (or
of none) is ignored and counted in ``foreign`` before it reaches the node. Two runs in one domain,
a player, a ``ros2 topic pub`` cannot change the run. A node that copies the run id can: a second
publisher is logged at once (``contested``), and a run message rejected while it is there stops the
run, naming both (``after_rejection``). On a topic without a header (the rate input) a message that
arrives while there are two publishers stops the node. Messages that arrive before the run id is
known are held, then handled in order (``adopt``).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable
from typing import Any

from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from gyro_sim.ros.cdr import FRAME_OFFSET, frame_id
from gyro_sim.ros.graph_names import UNNAMED, named_publishers, publisher_nodes
from gyro_sim.ros.qos import LOOP_QOS, reading
from gyro_sim.ros.runtime import ProcessNode
from gyro_sim.ros.topics import RunCodecs, run_codecs

Handler = Callable[[Any], None]


class RunGuard:
    """The run id of ``node``, its codecs, the messages held before it, and the foreign ones counted.

    Args:
        node: The node whose subscriptions these are, and which fails on an intrusion.
        run_id: The run's id if known ('' draws one when ``draws`` is true, else None until ``adopt``).
        draws: True for the plant, which draws the run's id when none is given.
    """

    NAMING_WAIT = 2.0
    """Wall time [s] a second publisher's line waits for the graph to know its node's name."""
    PENDING_LIMIT = 4096
    """Loop messages held while the run id is not known yet (then handled in order)."""

    def __init__(self, node: ProcessNode, run_id: str, draws: bool) -> None:
        self._node = node
        self.run_id: str | None = run_id or (secrets.token_hex(8) if draws else None)
        """The id of the run the node takes part in (None until the plant's is known)."""
        self.codecs: RunCodecs = run_codecs(self.run_id or "")
        self._pending: list[tuple[Handler, Any]] = []
        self.foreign: dict[str, int] = {}
        """Per topic, messages of other runs (or of no run) that were ignored."""
        self.contested: set[str] = set()
        """Loop topics on which a second publisher has been seen."""
        self._unnamed_since: dict[str, float] = {}
        self.guarded: list[Subscription] = []
        """Subscriptions to loop topics (``subscribe``, ``watch``), checked for a second publisher."""
        self.attributed: set[str] = set()
        """Topics of ``guarded`` whose messages are told apart one by one (by the run id; the recorder's
        ``/clock`` by its sequence): a second publisher there is logged, not fatal."""

    @property
    def held(self) -> int:
        """Messages held until the run id is known."""
        return len(self._pending)

    def adopt(self, run: str) -> list[tuple[Handler, Any]]:
        """Take part in ``run``; returns the messages held until now, in order, for the node to handle."""
        self.run_id, self.codecs = run, run_codecs(run)
        pending, self._pending = self._pending, []
        return pending

    def subscribe(self, msg_class: type, topic: str, callback: Handler, qos: QoSProfile = LOOP_QOS,
                  raw: bool = True, attributed: bool = True, on_foreign: Handler | None = None) -> Subscription:
        """Subscribe ``node`` to a topic on which it hears one peer of its run.

        ``attributed``: messages carry the run id as frame id; one of another run is counted and goes to
        ``on_foreign`` (the recorder files it). Otherwise a message that arrives while the topic has two
        publishers stops the node, or goes to ``on_foreign``. Readers keep every message (``reading``).
        """
        node = self._node
        publishers: list[Callable[[], int]] = []

        def by_count(msg: Any) -> None:
            if publishers[0]() > 1:
                if on_foreign is None:
                    self.intruded(topic)
                else:
                    on_foreign(msg)
                return
            callback(msg)

        def by_run(msg: Any) -> None:
            if self.run_id is None:
                if len(self._pending) < self.PENDING_LIMIT:
                    self._pending.append((by_run, msg))
                else:
                    self.count_foreign(topic, "held before the run id was known, beyond the limit")
                return
            prefix = self.codecs.prefix
            if msg[FRAME_OFFSET : FRAME_OFFSET + len(prefix)] == prefix:
                callback(msg)
                return
            self.count_foreign(topic, f"frame id {frame_id(msg)!r}, not the run id '{self.run_id}'")
            if on_foreign is not None:
                on_foreign(msg)

        sub = node.create_subscription(msg_class, topic, by_run if attributed else by_count, reading(qos), raw=raw)
        publishers.append(sub.handle.get_publisher_count)
        self.watch(sub, attributed)
        return sub

    def watch(self, sub: Subscription, attributed: bool) -> None:
        """Check ``sub``'s topic for a second publisher (``attributed``: its messages are told apart)."""
        self.guarded.append(sub)
        if attributed:
            self.attributed.add(sub.topic_name)

    def count_foreign(self, topic: str, what: str) -> None:
        """Count a message that is not of this run; the first per topic is logged with the publishers."""
        n = self.foreign.get(topic, 0)
        self.foreign[topic] = n + 1
        if n == 0:
            node = self._node
            self._node.logger.warning(
                f"ignoring a message on '{node.resolve_topic_name(topic)}' that is not of this run ({what}; "
                f"publishers: {', '.join(publisher_nodes(node, topic)) or 'gone'}); further ones are only counted "
                "(/diagnostics)")

    def check_publishers(self) -> None:
        """A second publisher on a loop topic, before or between messages (the node's steady check).

        Fatal where messages cannot be told apart, else logged.
        """
        for sub in self.guarded:
            if sub.get_publisher_count() > 1:
                if sub.topic_name not in self.attributed:
                    self.intruded(sub.topic_name)
                    return
                self._second_publisher(sub.topic_name)

    def _second_publisher(self, topic: str) -> None:
        """Logged once per topic, once the graph names the publishers (at most ``NAMING_WAIT`` s later)."""
        if topic in self.contested:
            return
        names = publisher_nodes(self._node, topic)
        first = self._unnamed_since.setdefault(topic, time.monotonic())
        if any(UNNAMED in n for n in names) and time.monotonic() - first < self.NAMING_WAIT:
            return
        self.contested.add(topic)
        self._node.logger.warning(f"a second publisher on '{topic}': {', '.join(names) or 'not yet named'}; only "
                                  f"the messages of run '{self.run_id}' take part (a node that copies the run id is "
                                  "caught by the lockstep checks and stops the run)")

    def after_rejection(self, topic: str) -> None:
        """A message of this run did not fit the lockstep: stop if ``topic`` has a second publisher.

        It may come from a node that copies the run id, and the one it replaced may have been used.
        """
        name = self._node.resolve_topic_name(topic)
        if name in self.attributed and (name in self.contested or len(publisher_nodes(self._node, topic)) > 1):
            self.intruded(topic)

    def intruded(self, topic: str) -> None:
        """Stop, naming the publishers of ``topic``: a message there may not be the peer's (discovery lags ~0.1 s)."""
        node = self._node
        if node.finished.done():
            return
        names = named_publishers(node, topic, 2)
        name = node.resolve_topic_name(topic)
        matched = max((sub.get_publisher_count() for sub in self.guarded if sub.topic_name == name), default=0)
        if matched > len(names):  # DDS matched a writer whose node the ROS graph does not list yet
            names.append(f"{matched - len(names)} more not yet in the ROS graph")
        node.fail(f"a second publisher on '{name}': {', '.join(names) or 'not yet named'}; "
                  "it sends messages that the loop cannot tell from its peer's, and one could change the run, so "
                  "it stops here (see the README, 'Foreign nodes'; a node killed in the last ~20 s lingers in the "
                  "graph until its lease ends: wait, or use another ROS_DOMAIN_ID)")

    def peers(self) -> list[str]:
        """The nodes publishing the guarded topics now."""
        return sorted({p for sub in self.guarded for p in publisher_nodes(self._node, sub.topic_name)})
