"""recorder_node: writes every loop message, as received, to a rosbag2 bag.

Subscribes with ``raw=True`` to the loop topics and ``run_parameters`` and hands
the CDR bytes to rosbags' Writer (no deserialisation); the bag's timestamps are
the messages' sim-time stamps. It takes part in the lockstep: every
``PROGRESS_EVERY`` steps it publishes on ``recorder/progress`` how many
steps are complete, and a plant with ``lockstep.recorder_window`` > 0 does not
run ahead of that by more than the window, so no message can be dropped.
Messages that are not of its run are kept apart, under ``<topic>/set_aside``.
"""

from __future__ import annotations

import shutil
import struct
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Header, String

from gyro_controller.laws import CONTROL_LAWS
from gyro_sim.bag.connections import encode_string
from gyro_sim.bag.paths import check_bag_path
from gyro_sim.bag.writer import BagWriter
from gyro_sim.core.parameters import ParameterError, as_str, as_strs
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError, encode_header, stamp_ns
from gyro_sim.ros.graph_names import named_publishers, publisher_nodes
from gyro_sim.ros.loop_node import LoopNode
from gyro_sim.ros.messages import message_class
from gyro_sim.ros.qos import INPUT_QOS, LOOP_QOS, STOP_QOS, reading
from gyro_sim.ros.run_guard import RunGuard
from gyro_sim.ros.runtime import main_for, raw_publisher
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import (
    CLOCK,
    CONTROL,
    ESTIMATES,
    IMU,
    IMU_TYPE,
    LOOP_TOPICS,
    PARAMETER_CHANGES,
    PARAMETERS,
    PARAMETERS_TYPE,
    PICKOFF_TOPICS,
    PROGRESS,
    PROGRESS_EVERY,
    RATE_APPLIED,
    RATE_INPUT,
    RATE_INPUT_TYPE,
    SET_ASIDE,
    STATE,
    STOP,
    TopicInfo,
    document_group,
    document_run,
    parse_parameter_change,
    parse_run_parameters,
    parse_stop,
    stop_text,
)


class RecorderNode(LoopNode):
    """Records the loop; with ``keep=True`` also keeps the raw messages in memory (``raw``)."""

    group = "recorder"
    node_name = "recorder_node"

    def __init__(self, keep: bool = False, **kwargs: Any) -> None:
        """Create the node and open the bag, if ``recorder.path`` is set.

        Args:
            keep: Keep every message in ``raw`` (for in-process runs); a process
                recording a long run keeps nothing, so its memory stays flat.
            kwargs: Passed to ``rclpy.node.Node``.
        """
        super().__init__(**kwargs)
        self._keep = keep
        self.started = False
        self.raw: dict[str, list[bytes]] = {}
        self.parameters: list[bytes] = []
        self._parameter_nodes: set[str] = set()
        wanted = as_strs(self.values["recorder.topics"])
        # behind a pick-off what the loop saw is recorded beside the truth, whatever recorder.topics lists
        self._expected = [t for t in (*LOOP_TOPICS, *PICKOFF_TOPICS)
                          if t.name in wanted or (self.cfg.readout is not None and t in PICKOFF_TOPICS)]
        self._complete = 0
        self.first_at = self.last_at = 0.0
        self._bag: BagWriter | None = None
        self._drain_timer: Timer | None = None
        self._drain_deadline = 0.0
        self.set_aside: dict[str, int] = {}
        """Per topic, messages that are not of the run (filed under ``<topic>/set_aside``)."""
        self._held_documents: list[tuple[Callable[[bytes], None], bytes]] = []  # before the run id is known
        self._asides: dict[str, Callable[[bytes], None]] = {}
        self._groups: dict[str, str] = {}  # node -> group, of the run_parameters vouched for
        self._unvouched: list[tuple[float, bytes, dict[str, Any]]] = []  # (deadline, raw, document)
        self._vouch_timer: Timer | None = None
        self.unstorable: dict[str, int] = {}
        """Per topic, messages that could not be stored (no stamp, a stamp before 1970): counted, not written."""
        path = as_str(self.values["recorder.path"])
        self._path = Path(path)
        if path:
            check_bag_path(self._path)
            try:
                self._bag = BagWriter(self._path, as_str(self.values["recorder.storage"]))
            except OSError as exc:
                raise ParameterError(f"parameter 'recorder.path' = '{path}': cannot create the bag: {exc}") from None
            extras = (TopicInfo(IMU, IMU_TYPE), TopicInfo(RATE_INPUT, RATE_INPUT_TYPE),
                      TopicInfo(RATE_APPLIED, RATE_INPUT_TYPE), TopicInfo(PARAMETER_CHANGES, PARAMETERS_TYPE),
                      TopicInfo(STOP, PARAMETERS_TYPE))
            for topic in (*self._expected, TopicInfo(PARAMETERS, PARAMETERS_TYPE), *extras):
                depth = INPUT_QOS.depth if topic.name in (RATE_INPUT, RATE_APPLIED) else LOOP_QOS.depth
                self._bag.add(topic.name, self.resolve_topic_name(topic.name), topic.msgtype, depth)
        self._publish_progress = raw_publisher(self.create_publisher(Header, PROGRESS, LOOP_QOS))
        self._counts = [0] * len(self._expected)
        self._first_steps: list[int | None] = [None] * len(self._expected)  # of each topic's first message
        self.missed: dict[str, int] = {}
        """Per topic, steps lost (only by a recorder that joined a run under way)."""
        self._counted = [True] * len(self._expected)  # which topics make a step complete ('estimates': adaptive laws)
        self._loop_subs: list[Subscription] = []
        for index, topic in enumerate(self._expected):
            self.raw[topic.name] = []
            aside = self._set_aside_for(topic)
            record = self._in_sequence(index, topic.name, self._recorder_for(index, topic.name), aside)
            if topic.name == CLOCK:  # a Clock has no header, no run id: only the sequence tells
                sub = self.create_subscription(Clock, CLOCK, record, reading(LOOP_QOS), raw=True)
                self.guard.watch(sub, attributed=True)  # a second publisher is logged, not fatal
            else:
                sub = self.loop_subscription(message_class(topic.msgtype), topic.name, record, on_foreign=aside)
            self._loop_subs.append(sub)
        self._on_parameters = self._document_recorder(PARAMETERS, self._vouch_parameters)
        self.create_subscription(String, PARAMETERS, self._on_parameters, LOOP_QOS, raw=True)
        self.raw[PARAMETER_CHANGES] = []
        self._on_parameter_change = self._document_recorder(PARAMETER_CHANGES, self._store_parameter_change)
        self.create_subscription(String, PARAMETER_CHANGES, self._on_parameter_change, LOOP_QOS, raw=True)
        # 'imu' (every imu.decimation steps), the true-rate input and the plant's account of the rate it
        # applied are recorded as they come, not counted for the lockstep.
        self.raw[IMU], self.raw[RATE_INPUT], self.raw[RATE_APPLIED] = [], [], []
        self.create_subscription(Imu, IMU, self._extra_recorder(IMU), LOOP_QOS, raw=True)
        self.loop_subscription(Vector3Stamped, RATE_INPUT, self._extra_recorder(RATE_INPUT), INPUT_QOS,
                               attributed=False, on_foreign=self._set_aside_for(TopicInfo(RATE_INPUT, RATE_INPUT_TYPE)))
        self.loop_subscription(Vector3Stamped, RATE_APPLIED, self._extra_recorder(RATE_APPLIED), INPUT_QOS,
                               on_foreign=self._set_aside_for(TopicInfo(RATE_APPLIED, RATE_INPUT_TYPE)))
        # Why the run stopped early, if it did: peers' stops, its own, those of an in-process graph's nodes.
        self.create_subscription(String, STOP, self._on_stop_document, STOP_QOS, raw=True)
        self.stops: list[str] = []
        """The run's stop documents (YAML) written to the bag."""
        self._topic_names = ", ".join(t.name for t in self._expected)
        self.watchdog.progressed("the loop's first step")
        self._ready_timer: Timer | None = steady_timer(self, 0.01, self._announce_ready)

    def _announce_ready(self) -> None:
        """Progress t = 0 once a writer is matched on every recorded topic: the plant may start.

        ``state``, ``control`` and ``/clock`` always have one; ``estimates`` once the graph lists its
        writer (a law without estimator has none).
        """
        if self.run_id is None or self._ready_timer is None:
            return
        for topic, sub in zip(self._expected, self._loop_subs, strict=True):
            needed = 1 if topic.name != ESTIMATES or self.count_publishers(topic.name) else 0
            if sub.get_publisher_count() < needed:
                return
        self._ready_timer.cancel()
        self._ready_timer = None
        self._publish_progress(encode_header(0, self.run_id))

    @property
    def progress_step(self) -> int:
        """Steps recorded completely (every loop topic)."""
        return self._complete

    @property
    def recorded(self) -> dict[str, int]:
        """Messages recorded so far, per loop topic."""
        return {topic.name: n for topic, n in zip(self._expected, self._counts, strict=True)}

    def describe(self) -> str:
        """Where it records."""
        return f"bag {self._path}" if self._bag is not None else "no bag (recorder.path is empty)"

    def summary_line(self) -> str:
        """Steps recorded, the bag, and what could not be stored."""
        left_out = f"; not stored (no valid stamp): {self.unstorable}" if self.unstorable else ""
        joined = max(k or 0 for k in self._first_steps)
        if joined:
            left_out += f"; joined at step {joined}" + (f", lost steps per topic {self.missed}" if self.missed else "")
        bag = f"; bag {self._path}" if as_str(self.values["recorder.path"]) else ""
        return f"{super().summary_line()}{bag}{left_out}"

    def _document_recorder(self, topic: str, store: Callable[[bytes, dict[str, Any]], None]) -> Callable[[bytes], None]:
        """A ``run_parameters`` or ``parameter_changes`` document: stored if of this run, else set aside."""
        aside = self._set_aside_for(TopicInfo(topic, PARAMETERS_TYPE))
        parse = parse_run_parameters if topic == PARAMETERS else parse_parameter_change

        def on_message(raw: bytes) -> None:
            if self.run_id is None:
                self._held_documents.append((on_message, raw))
                return
            try:
                doc = parse(raw)
            except CdrError as exc:
                self.reject(topic, "not a document of the loop", str(exc))
                return
            if document_run(doc) != self.run_id:
                self.guard.count_foreign(topic, f"of run '{document_run(doc)}' from {doc['node']}")
                aside(raw)
                return
            store(raw, doc)

        return on_message

    def adopt_run(self, run: str, plant: str) -> None:
        """Take part in ``run``; then store the documents that came before."""
        super().adopt_run(run, plant)
        held, self._held_documents = self._held_documents, []
        for handle, raw in held:
            handle(raw)

    def _in_sequence(self, index: int, topic: str, record: Callable[[bytes], None],
                     aside: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """A loop topic holds one message per step, in order: the next step's is recorded, any other set aside.

        For ``/clock`` (no header, no run id) this is the only check: a Clock is nothing but its stamp, so
        whoever sent the next one, the bytes stored are the plant's. On the other topics it keeps the
        messages of a node that copies the run id out of the loop's topics (the run then stops, see
        ``LoopNode.reject``). A stamp that cannot be stored (< 0) goes on to ``unstorable``.

        A recorder that joins a run under way (the plant started without it, after
        ``lockstep.recorder_grace``) records from the first message it gets on each topic (the writers'
        transient-local history, then what comes); the plant does not wait for it, so it may lose
        messages: a later step then goes on, and the steps lost are counted in ``missed``.
        """
        counts, dt_ns, steps = self._counts, self.cfg.dt_ns, self.cfg.steps

        def on_message(raw: bytes) -> None:
            stamp = stamp_ns(raw) if len(raw) >= 12 else -1
            k, rest = divmod(stamp, dt_ns) if stamp >= 0 else (-1, 0)
            expected = counts[index]
            if stamp < 0 or (not rest and k == expected):
                record(raw)
                return
            joined = self._first_steps[index]
            if not rest and expected < k < steps and (joined is None or joined > 0):
                if joined is None:
                    self._first_steps[index] = k
                else:
                    self._lost(topic, expected, k)
                counts[index] = k
                record(raw)
                return
            self.guard.count_foreign(topic, f"stamp {stamp} ns, while the run's next is {expected * dt_ns} ns")
            aside(raw)

        return on_message

    def _lost(self, topic: str, first: int, stop: int) -> None:
        """Steps ``first`` … ``stop − 1`` of ``topic`` never came (a late recorder that fell behind)."""
        n = self.missed.get(topic, 0)
        self.missed[topic] = n + stop - first
        if n == 0:
            self.logger.warning(f"lost steps {first} to {stop - 1} of '{topic}': the plant does not wait for a "
                                "recorder that joined late, and this one fell behind; further losses are counted")

    def _on_stop_document(self, raw: bytes) -> None:
        try:
            doc = parse_stop(raw)
        except CdrError:
            return  # LoopNode._on_stop counts it
        if self.run_id is not None and doc["run"] == self.run_id:
            self.record_stop(doc["node"], doc["why"])

    def record_stop(self, node: str, why: str) -> None:
        """Write why ``node`` stopped the run early (``lockstep/stop``, at the sim time of the steps recorded)."""
        text = stop_text(node, self.run_id or "", why)
        if text in self.stops:
            return
        self.stops.append(text)
        self._write(STOP, self._complete * self.cfg.dt_ns, encode_string(text))

    def announce_stop(self, why: str) -> None:
        """Tell the peers, and the bag (a process's own stop is announced after its last spin)."""
        self.record_stop(self.get_fully_qualified_name(), why)
        super().announce_stop(why)

    def _vouch_parameters(self, raw: bytes, doc: dict[str, Any]) -> None:
        """A ``run_parameters`` document of the run: stored once the node it names is seen doing its part.

        rclpy 7.1.6 does not say who sent a message, and any node can copy the run id: a document
        naming a node that does not publish its group's topic (a player that republishes a bag's
        documents vouches for them by publishing that topic itself) is set aside after
        ``RunGuard.NAMING_WAIT`` s (discovery lags), and a second document for a node, or for a group the
        run has one of, stops the run naming both: the bag cannot tell which is the run's.
        """
        self._unvouched.append((time.monotonic() + RunGuard.NAMING_WAIT, raw, doc))
        self._check_documents()

    def _check_documents(self, final: bool = False) -> None:
        """Store the documents now vouched for; set aside those past their wait (all that are left if ``final``)."""
        progressed = True
        while progressed and self._unvouched:
            progressed, waiting = False, []
            for deadline, raw, doc in self._unvouched:
                node, group = str(doc["node"]), document_group(doc)
                topic = GROUP_TOPICS.get(group)
                doers = publisher_nodes(self, topic) if topic is not None else []
                if node in doers or any(self._groups.get(d) == "player" for d in doers):
                    self._accept_parameters(raw, doc, node, group)
                    progressed = True
                elif topic is None or final or time.monotonic() > deadline:
                    what = f"of group '{group}', which the loop has not" if topic is None else \
                        f"of group '{group}', which publishes no '{topic}'"
                    self.guard.count_foreign(PARAMETERS, f"a document naming {node} {what}")
                    self._set_aside_for(TopicInfo(PARAMETERS, PARAMETERS_TYPE))(raw)
                else:
                    waiting.append((deadline, raw, doc))
            self._unvouched = waiting
        if self._unvouched and self._vouch_timer is None:
            self._vouch_timer = steady_timer(self, 0.1, self._check_documents)
        elif not self._unvouched and self._vouch_timer is not None:
            self._vouch_timer.cancel()
            self._vouch_timer = None

    def _accept_parameters(self, raw: bytes, doc: dict[str, Any], node: str, group: str) -> None:
        rival = node if node in self._groups else next(
            (n for n, g in self._groups.items() if g == group and group in ONE_PER_RUN), None)
        if rival is not None:
            self.fail(f"two '{PARAMETERS}' documents of run '{self.run_id}' for its {group}: {rival} and {node} "
                      f"(publishers of '{PARAMETERS}': {', '.join(named_publishers(self, PARAMETERS))}); a second "
                      f"{group}, or a node that copies the run id: the bag cannot tell which is the run's")
            return
        self._groups[node] = group
        self._store_parameters(raw, doc)

    def _store_parameter_change(self, raw: bytes, doc: dict[str, Any]) -> None:
        """A run-time change, stored at the sim time of the step it took effect.

        Only of a node whose ``run_parameters`` were vouched for, and of its own group's parameters;
        anything else is set aside.
        """
        node, changes = str(doc["node"]), doc["changes"]
        group = self._groups.get(node)
        own = {spec.name for spec in SCHEMA.for_group(group)} if group in GROUP_TOPICS else set()
        if group is None or not set(changes) <= own:
            why = "no run_parameters of it were vouched for" if group is None else \
                f"changes {sorted(set(changes) - own)}, not of its group '{group}'"
            self.guard.count_foreign(PARAMETER_CHANGES, f"a change naming {node}: {why}")
            self._set_aside_for(TopicInfo(PARAMETER_CHANGES, PARAMETERS_TYPE))(raw)
            return
        step = int(doc["step"])
        if self._keep:
            self.raw[PARAMETER_CHANGES].append(raw)
        self._write(PARAMETER_CHANGES, step * self.cfg.dt_ns, raw)

    def _recorder_for(self, index: int, topic: str) -> Callable[[bytes], None]:
        """A lockstep topic: kept and written as it comes, and counted towards the complete steps."""
        keep_and_write = self._storer(topic)
        counts = self._counts

        def on_message(raw: bytes) -> None:
            if keep_and_write(raw):
                counts[index] += 1
                self._on_recorded()

        return on_message

    def _extra_recorder(self, topic: str) -> Callable[[bytes], None]:
        """A topic recorded as it comes (not counted for the lockstep)."""
        store = self._storer(topic)

        def on_message(raw: bytes) -> None:
            store(raw)

        return on_message

    def _set_aside_for(self, topic: TopicInfo) -> Callable[[bytes], None]:
        """Messages of ``topic`` that are not of the run: filed under ``<topic>/set_aside``.

        They are kept as they came, apart, and the analysis leaves them out (and says how many).
        One filer per topic (its bag connection is made at the first message).
        """
        if topic.name in self._asides:
            return self._asides[topic.name]
        name = f"{topic.name}{SET_ASIDE}"
        store: Callable[[bytes], bool] | None = None

        def on_message(raw: bytes) -> None:
            nonlocal store
            self.set_aside[topic.name] = self.set_aside.get(topic.name, 0) + 1
            if store is None:
                self.logger.warning(f"messages on '{self.resolve_topic_name(topic.name)}' that are not of run "
                                    f"'{self.run_id}' are filed under '{self.resolve_topic_name(name)}'")
                if self._bag is not None:
                    try:
                        self._bag.add(name, self.resolve_topic_name(name), topic.msgtype, LOOP_QOS.depth)
                    except OSError as exc:
                        self._write_failed(exc)
                self.raw[name] = []
                # Documents are stored at t = 0, as the run's own are.
                store = self._storer(name, (lambda _: 0) if topic.msgtype == PARAMETERS_TYPE else stamp_ns)
            store(raw)

        self._asides[topic.name] = on_message
        return on_message

    def _storer(self, topic: str, stamp_of: Callable[[bytes], int] = stamp_ns) -> Callable[[bytes], bool]:
        """Keep (in memory runs) and write a message of ``topic``; nothing is written once the bag is closed.

        Returns True if the message was stored; a message without a storable stamp is counted in
        ``unstorable`` and logged once per topic, and the recorder goes on.
        """
        store = self.raw[topic].append if self._keep else None
        writable = self._bag is not None and topic in self._bag

        def on_message(raw: bytes) -> bool:
            try:
                stamp = stamp_of(raw)
            except struct.error:
                return self._unstorable(topic, f"{len(raw)} bytes, too short for a header stamp")
            if stamp < 0:
                return self._unstorable(topic, f"stamp {stamp} ns is before 1970 (a bag stores unsigned stamps)")
            if store is not None:
                store(raw)
            return self._write(topic, stamp, raw) if writable else True

        return on_message

    def _write(self, topic: str, stamp: int, raw: bytes) -> bool:
        """Write to the bag, if there is one; a failed write ends the recording (``_write_failed``)."""
        if self._bag is None:
            return True
        try:
            self._bag.write(topic, stamp, raw)
        except OSError as exc:
            self._write_failed(exc)
            return False
        return True

    def _unstorable(self, topic: str, why: str) -> bool:
        count = self.unstorable.get(topic, 0) + 1
        self.unstorable[topic] = count
        if count == 1:
            self.logger.warning(f"a message on '{topic}' cannot be stored ({why}); it is left out and counted")
        return False

    def _write_failed(self, exc: OSError) -> None:
        """The disk is full (or gone): one line with the path and the free space; the bag so far stays readable."""
        try:
            free = f"{shutil.disk_usage(self._path.parent).free / 2**20:.1f} MiB free"
        except OSError:
            free = "free space unknown"
        bag, self._bag = self._bag, None
        if bag is not None:
            bag.abandon()
        self.fail(f"cannot write the bag {self._path}: {exc.strerror or exc} ({free} on its file system)")

    def _store_parameters(self, raw: bytes, doc: dict[str, Any]) -> None:
        node = doc["node"]
        self.parameters.append(raw)
        self._parameter_nodes.add(node)
        law = CONTROL_LAWS.get(str(doc["parameters"].get("law"))) if doc.get("group") == "controller" else None
        if law is not None and not law.adaptive and ESTIMATES in (t.name for t in self._expected):
            # No estimator takes part: a step is complete without 'estimates' (else the plant waits forever).
            self._counted[[t.name for t in self._expected].index(ESTIMATES)] = False
            self._on_recorded()
        self._write(PARAMETERS, 0, raw)

    def _on_recorded(self) -> None:
        complete = min(c for c, counted in zip(self._counts, self._counted, strict=True) if counted)
        if complete == self._complete:
            return
        self.last_at = time.monotonic()
        if not self.started:
            self.started, self.first_at = True, self.last_at
            joined = max(k or 0 for k in self._first_steps)
            if joined:
                self.logger.warning(f"joined the run at step {joined} of {self.cfg.steps}: steps 0 to {joined - 1} "
                                    "are not in the bag (the plant started without a recorder; give it the "
                                    "recorder's params file, or a longer lockstep.recorder_grace, to wait for one)")
        self._complete = complete
        self.watchdog.progressed("step {} of {}", complete, self._topic_names)
        if complete % PROGRESS_EVERY == 0 or complete == self.cfg.steps:
            self._publish_progress(encode_header(complete * self.cfg.dt_ns, self.run_id or ""))
        if complete == self.cfg.steps:
            self._drain_timer = steady_timer(self, 0.01, self._drain)
            self._drain_deadline = time.monotonic() + 2.0

    def missing_parameters(self, nodes: Iterable[str] | None = None) -> set[str]:
        """Which of ``nodes`` (default: the recorded topics' publishers) have not sent ``run_parameters`` yet."""
        if nodes is None:
            nodes = {n for topic in self._expected for n in publisher_nodes(self, topic.name)}
        return set(nodes) - self._parameter_nodes

    def _drain(self) -> None:
        """Close once every publisher of the loop topics has sent its parameters (≤ 2 s)."""
        missing = self.missing_parameters()
        if missing and time.monotonic() < self._drain_deadline:
            return
        if missing:
            self.logger.warning(f"no '{PARAMETERS}' from {sorted(missing)}, publishers of the loop's topics: "
                                "if they took part, the bag lacks their parameters (a foreign node sends none)")
        if self._drain_timer is not None:
            self._drain_timer.cancel()
        self.close()
        self.finish()

    def close(self) -> None:
        """Finalise the bag (metadata included); safe to call twice."""
        if self._unvouched and self._bag is not None:
            self._check_documents(final=True)
        bag, self._bag = self._bag, None
        if bag is not None:
            try:
                bag.close()
            except OSError as exc:
                self.fail(f"cannot finish the bag {self._path}: {exc.strerror or exc}")

    def close_outputs(self) -> None:
        """Close the bag."""
        self.close()

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        Node.destroy_node(self)


GROUP_TOPICS = {"plant": STATE, "controller": CONTROL, "estimator": ESTIMATES, "recorder": PROGRESS,
                "player": PARAMETERS}
"""The topic a node of each group publishes: a document naming a node is vouched for by the graph."""
ONE_PER_RUN = ("plant", "controller", "estimator", "recorder")
"""Groups a run has one node of."""


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder in its own process."""
    return main_for(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
