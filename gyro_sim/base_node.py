"""What every loop node shares: parameters from the schema, QoS, watchdog, main()."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Callable, Sequence

import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String

from gyro_sim.cdr import CdrError, stamp_ns
from gyro_sim.config import LoopConfig
from gyro_sim.parameters import SCHEMA, SPECS, ParameterError, ParameterSpec, Value, check_value, specs_for
from gyro_sim.topics import PARAMETERS

LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=64,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Reliable and transient-local, so a message sent before a late peer matched still
reaches it. Depth 64 covers what can be in flight: one or two messages between
lockstep peers, at most ``lockstep.recorder_window`` (<= 48) to the recorder.
(Depth 1000 cost ~10 % of the loop's speed.)"""

EXIT_OK, EXIT_FAILURE, EXIT_BAD_PARAMETER = 0, 1, 2


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(
        name=spec.name,
        description=spec.description,
        additional_constraints=f"allowed: {spec.allowed}",
        read_only=spec.read_only,
    )
    scalar = spec.default
    if isinstance(scalar, float) and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.minimum is None else float(spec.minimum),
            to_value=math.inf if spec.maximum is None else float(spec.maximum))]
    elif isinstance(scalar, int) and not isinstance(scalar, bool) and spec.minimum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum),
                                        to_value=int(spec.maximum if spec.maximum is not None else 2**62))]
    return d


def declare_loop_parameters(node: Node, group: str) -> dict[str, Value]:
    """Declare the shared parameters and those of ``group``; return validated values.

    Raises:
        ParameterError: naming the first bad parameter and its allowed range.
    """
    values: dict[str, Value] = {s.name: s.default for s in SCHEMA}
    for spec in specs_for(group):
        try:
            value = node.declare_parameter(spec.name, spec.default, _descriptor(spec)).value
        except Exception as exc:  # rclpy's type and range exceptions
            raise ParameterError(f"parameter '{spec.name}': {exc}; allowed: {spec.allowed}") from None
        values[spec.name] = check_value(spec, value)
    return values


class Rejected(Exception):
    """An incoming loop message a node does not accept; ``kind`` says why (counted per kind)."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind} ({detail})")
        self.kind, self.detail = kind, detail


class LoopNode(Node):
    """Base of the loop's nodes: validated parameters, watchdog and exit status.

    Subclasses call ``finish`` when their part of the run is over and ``fail``
    on an error; ``finished`` then holds the process exit code.
    """

    group = ""
    node_name = ""
    started = True
    """False while a node waits for its peers before step 0 (the startup timeout applies)."""
    watch_topics: tuple[tuple[str, type, str, bool], ...] = ()
    """(topic, message class, publishing peer, required) of the peers' topics: reported, and
    probed, when the lockstep times out; a required topic without a publisher is named."""
    PROBE_TIME = 0.5

    def __init__(self, **kwargs) -> None:
        """Create the node; raises ParameterError before any step on a bad value."""
        super().__init__(self.node_name, **kwargs)
        self.values = declare_loop_parameters(self, self.group)
        self.cfg = LoopConfig.from_values(self.values)
        self.finished = Future()
        self._pending: dict[str, Value] = {}
        self._progress_count = 0
        self._seen_count = -1
        self._last_progress = time.monotonic()
        self._waiting_for: tuple = ("the first message",)
        self._params_pub = self.create_publisher(String, PARAMETERS, LOOP_QOS)
        self._params_pub.publish(String(data=yaml.safe_dump(
            {"node": self.get_fully_qualified_name(),
             "parameters": {s.name: self.values[s.name] for s in specs_for(self.group)}},
            sort_keys=False)))
        self._publishers_seen: dict[str, list[str]] | None = None
        self._probe: dict[str, int] | None = None
        self._probe_started = 0.0
        self._probe_subs: list = []
        self.rejected: dict[str, int] = {}
        """Rejected incoming messages, by kind ("'state': non-finite values", …)."""
        self._watchdog = self.create_timer(0.25, self._check_progress)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def progressed(self, *waiting_for) -> None:
        """Note that the lockstep advanced and what the node waits for next.

        Args:
            waiting_for: A format string and its arguments, formatted only on a timeout
                (this runs several times a step).
        """
        self._progress_count += 1
        self._waiting_for = waiting_for

    def decode_step(self, codec, raw: bytes, first: int, last: int) -> tuple[int, tuple[float, ...]]:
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
            self.get_logger().warning(f"rejected a message on {key} ({detail}); "
                                      f"further ones of this kind are only counted")

    def peers_report(self) -> str:
        """Node-specific additions to the timeout message (none by default)."""
        return ""

    def _check_progress(self) -> None:
        if self.finished.done():
            return
        now = time.monotonic()
        if self._progress_count != self._seen_count:
            self._seen_count, self._last_progress = self._progress_count, now
            if self._publishers_seen is None and self.started:  # to tell later who is gone
                self._publishers_seen = {t[0]: self.publisher_nodes(t[0]) for t in self.watch_topics}
            return
        started = self.started
        limit = self.values["lockstep.timeout" if started else "lockstep.startup_timeout"]
        if now - self._last_progress > limit:
            if self._probe is None and started and self.watch_topics:
                self._start_probe(now)
                return
            if self._probe is not None and now - self._probe_started < self.PROBE_TIME:
                return
            what = self._waiting_for[0].format(*self._waiting_for[1:]) if len(self._waiting_for) > 1 \
                else self._waiting_for[0]
            kind = "lockstep" if started else "startup"
            self.fail(f"{kind} timeout: no progress for {limit:g} s while waiting for {what}"
                      f"{self._peers_report()}{self.peers_report()}")

    def _start_probe(self, now: float) -> None:
        """Subscribe afresh to the peers' topics: a live writer re-sends its latest
        (transient-local) samples, a killed one cannot, even while DDS still lists it."""
        self._probe, self._probe_started = {}, now
        for topic, msg_class, _, _ in self.watch_topics:
            def got(raw: bytes, topic=topic) -> None:
                self._probe[topic] = max(stamp_ns(raw) // self.cfg.dt_ns, self._probe.get(topic, -1))
            self._probe_subs.append(self.create_subscription(msg_class, topic, got, LOOP_QOS, raw=True))

    def _peers_report(self) -> str:
        """One clause per watched topic: who answers, who is listed but silent, who is gone,
        or that no node publishes a required topic."""
        parts = []
        for topic, _, peer, required in self.watch_topics:
            now = self.publisher_nodes(topic)
            before = (self._publishers_seen or {}).get(topic, [])
            if self._probe is not None and topic in self._probe:
                who = f"{', '.join(now)} answers" if now else "answered, then its publisher left"
                parts.append(f"'{topic}': {who}, last at step {self._probe[topic]}")
            elif now and self._probe is not None:
                parts.append(f"'{topic}': {', '.join(now)} listed but not answering in {self.PROBE_TIME:g} s "
                             f"(killed or hung)")
            elif not now and before:
                parts.append(f"{', '.join(before)} (publisher of '{topic}') is gone")
            elif not now and required:
                parts.append(f"no node publishes '{topic}' ({peer})")
        return "".join(f"; {p}" for p in parts)

    def publisher_nodes(self, topic: str) -> list[str]:
        """Fully qualified names of the nodes publishing ``topic`` now."""
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_publishers_info_by_topic(self.resolve_topic_name(topic)))

    def subscriber_nodes(self, topic: str) -> list[str]:
        """Fully qualified names of the nodes subscribed to ``topic`` now."""
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic)))

    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            for p in params:
                spec = SPECS.get(p.name)
                if spec is not None:
                    check_value(spec, p.value)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending.update({p.name: p.value for p in params if p.name in SPECS})
        return SetParametersResult(successful=True)

    def apply_pending(self, k: int) -> bool:
        """Apply accepted run-time parameter changes before step k; True if any."""
        if not self._pending:
            return False
        for name, value in self._pending.items():
            self.get_logger().info(f"parameter '{name}' = {value!r} takes effect at step {k}")
        self.values.update(self._pending)
        self._pending.clear()
        self.cfg = LoopConfig.from_values(self.values)
        return True

    def finish(self) -> None:
        """End this node's part of the run with exit code 0."""
        if not self.finished.done():
            self.finished.set_result(EXIT_OK)

    def fail(self, message: str, code: int = EXIT_FAILURE) -> None:
        """Log ``message`` once and end the run with a non-zero exit code."""
        if not self.finished.done():
            self.get_logger().error(message)
            self.finished.set_result(code)


def raw_publisher(publisher) -> Callable[[bytes], None]:
    """Return a function that publishes serialized bytes on ``publisher``.

    It calls the rclpy C++ publisher directly (``Publisher.handle``), skipping
    ``Publisher.publish``'s type dispatch and handle lock: ~1 µs a message.
    The node must not destroy the publisher while it is in use.
    """
    return publisher.handle.publish_raw


def make_executor(kind: str, context=None):
    """Return the EventsExecutor (``events``, the fast default) or a SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; allowed: 'events', 'single'")


def spin_until_finished(executor, nodes: Sequence[LoopNode], tick: Callable[[], None] | None = None) -> None:
    """Spin until every node is finished or one failed.

    The EventsExecutor of rclpy 7.1.6 can hang in a spin without timeout, so
    this spins in slices of 0.1 s and calls ``tick`` (if given) after each.
    """
    while True:
        waiting = [n.finished for n in nodes if not n.finished.done()]
        if not waiting or any(n.finished.done() and n.finished.result() != EXIT_OK for n in nodes):
            return
        if not nodes[0].context.ok():  # SIGINT/SIGTERM: rclpy's handler shut the context down
            raise ExternalShutdownException()
        executor.spin_until_future_complete(waiting[0], timeout_sec=0.1)
        if tick is not None:
            tick()


def close_all(executor, nodes: Sequence[Node], context=None) -> None:
    """Tear down in the order that frees every DDS entity now: the executor first
    (it holds the nodes' handles), then the nodes, then the context."""
    if executor is not None:
        executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)


def wait_for_acks(nodes: Sequence[Node], timeout_s: float = 2.0) -> None:
    """Wait, at most ``timeout_s`` in all, until the loop topics' last messages are acknowledged.

    A node that exits right after its last publish could otherwise take that
    message with it (reliable QoS delivers only while the writer lives).
    """
    from rclpy.duration import Duration

    from gyro_sim.topics import LOOP_TOPICS

    deadline = time.monotonic() + timeout_s
    for node in nodes:
        loop = {node.resolve_topic_name(t.name) for t in LOOP_TOPICS}
        for pub in node.publishers:
            if pub.topic_name in loop:
                left = max(deadline - time.monotonic(), 0.0)
                if not pub.wait_for_all_acked(Duration(seconds=left)):
                    node.get_logger().warning(f"last messages on '{pub.topic_name}' not acknowledged")


def main_for(node_class: Callable[..., LoopNode], argv: Sequence[str] | None = None) -> int:
    """The Jazzy ``main()`` of one loop node in its own process; returns the exit code.

    Args:
        node_class: The node to run.
        argv: Command line (default ``sys.argv``); ``--executor events|single``
            chooses the executor, ROS arguments follow ``--ros-args``.
    """
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog=node_class.__name__)
    parser.add_argument("--executor", choices=("events", "single"), default="events",
                        help="executor (default: events, the fast one)")
    opts = parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = executor = None
    try:
        try:
            node = node_class()
        except ParameterError as exc:
            print(f"[{node_class.node_name}] error: {exc}", file=sys.stderr)
            return EXIT_BAD_PARAMETER
        executor = make_executor(opts.executor)
        executor.add_node(node)
        spin_until_finished(executor, [node])
        wait_for_acks([node])
        return node.finished.result()
    except (KeyboardInterrupt, ExternalShutdownException):
        # A requested stop, as in ros2/demos: outputs are closed in `finally`, exit 0.
        print(f"[{node_class.node_name}] stopped by signal", file=sys.stderr)
        return EXIT_OK
    finally:
        close_all(executor, [node] if node is not None else [])
