"""Base of the lockstep nodes: parameters from the schema, the latched run documents, the stop, message checks.

The run id and the defence against other runs (``run_guard``), the watchdog (``watchdog``), the node's
``/diagnostics`` (``diagnostics``) and the process around a node (``runtime``) are their own modules.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import yaml
from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from std_msgs.msg import String

from gyro_sim.core.parameters import ParameterError, Value, as_float
from gyro_sim.core.yaml_text import load_yaml
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError, decode_string
from gyro_sim.ros.diagnostics import Diagnostics
from gyro_sim.ros.graph_names import named_publishers
from gyro_sim.ros.parameters import ParameterChanges, declare_parameters
from gyro_sim.ros.qos import LOOP_QOS, STOP_QOS
from gyro_sim.ros.run_guard import RunGuard
from gyro_sim.ros.runtime import STOP_REQUESTED, ProcessNode, command_line_parameters
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import (
    PARAMETER_CHANGES,
    PARAMETERS,
    RUN_ID,
    STOP,
    RunCodecs,
    document_group,
    document_run,
    parameter_change_text,
    parse_parameter_change,
    parse_run_parameters,
    parse_stop,
    run_parameters_text,
    stop_text,
)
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
    draws_run_id = False
    """True for the plant: with an empty ``lockstep.run_id`` it draws the run's id; the others take it."""
    passes_stops_on = False
    """True for the plant, which every peer has matched: a peer's stop, heard here, goes on to the rest of the run.

    A stop is volatile: a peer discovered after the stopping node sent it would never hear it and would wait out its
    start-up timeout."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; raises ParameterError before any step on a bad value."""
        super().__init__(**kwargs)
        self._created = time.monotonic()
        self.values: dict[str, Value] = declare_parameters(self, SCHEMA, self.group)
        self.cfg = LoopConfig.from_values(self.values, whole=False)
        run = str(self.values["lockstep.run_id"])
        if run and not RUN_ID.fullmatch(run):
            raise ParameterError(f"parameter 'lockstep.run_id' = {run!r}; allowed: 1 to 32 letters, digits, "
                                 "'_' or '-' (it is sent as header.frame_id), or '' (the plant draws one)")
        self.guard = RunGuard(self, run, self.draws_run_id)
        """The run id, the messages held before it and those of other runs, the loop topics' publishers."""
        self._sent: set[str] = set()  # the documents this node published (run_parameters, parameter_changes)
        self._changes = ParameterChanges(self, SCHEMA, lambda changes: LoopConfig.from_values(
            {**self.values, **changes}, whole=False))
        self._params_pub = self.create_publisher(String, PARAMETERS, LOOP_QOS)
        self.rejected: dict[str, int] = {}
        """Rejected incoming messages, by kind ("'state': non-finite values", …)."""
        self._stop_pub = self.create_publisher(String, STOP, STOP_QOS)
        self._changes_pub = self.create_publisher(String, PARAMETER_CHANGES, LOOP_QOS)
        self.create_subscription(String, STOP, self._on_stop, STOP_QOS, raw=True)
        self._plants: dict[str, str] = {}  # run id -> plant, from the run_parameters seen
        self.create_subscription(String, PARAMETERS, self._on_run_parameters, LOOP_QOS, raw=True)
        self.create_subscription(String, PARAMETER_CHANGES, self._check_parameter_change, LOOP_QOS, raw=True)
        self.watchdog = Watchdog(self, self, self.watched)  # watched() once the subclass is built
        self._checks = steady_timer(self, 0.25, self._check)
        self.diagnostics = Diagnostics(self, self, self.diagnostic_values)
        if self.run_id is not None:
            self._publish_run_parameters()

    @property
    def run_id(self) -> str | None:
        """The id of the run this node takes part in (None until the plant's is known)."""
        return self.guard.run_id

    @property
    def codecs(self) -> RunCodecs:
        """The loop messages' codecs, with this run's id as frame id."""
        return self.guard.codecs

    def _check(self) -> None:
        """The steady check (4 Hz of wall time): second publishers, then the lockstep's progress."""
        if not self.finished.done():
            self.guard.check_publishers()
        self.watchdog.check()

    def _publish_run_parameters(self) -> None:
        own = {s.name: self.values[s.name] for s in SCHEMA.for_group(self.group)}
        self._publish_document(self._params_pub, run_parameters_text(self.get_fully_qualified_name(), own, self.group,
                                                                     self.run_id or ""))

    def _publish_document(self, publisher: Publisher, text: str) -> None:
        self._sent.add(text)
        publisher.publish(String(data=text))

    def _not_sent_by_me(self, topic: str, raw: bytes, doc: dict[str, Any]) -> bool:
        """A document of this run that names this node but that it did not send: stop, naming the publishers.

        Any node can copy the run id and a node's name (rclpy 7.1.6 does not say who sent a message); the
        node named knows what it sent, so a forgery of its documents cannot pass for the run's.
        """
        if doc["node"] != self.get_fully_qualified_name() or document_run(doc) != self.run_id or \
                decode_string(raw) in self._sent:
            return False
        self.fail(f"a '{topic}' document of run '{self.run_id}' names this node, which did not send it "
                  f"(publishers of '{self.resolve_topic_name(topic)}': {', '.join(named_publishers(self, topic, 2))}): "
                  "a node copies the run id; stopping, so the bag cannot hold it as the run's")
        return True

    def _check_parameter_change(self, raw: bytes) -> None:
        try:
            doc = parse_parameter_change(raw)
        except CdrError:
            return  # the recorder counts and reports these
        self._not_sent_by_me(PARAMETER_CHANGES, raw, doc)

    def _on_run_parameters(self, raw: bytes) -> None:
        """A plant's document names its run: the first one is this node's run, if it has none yet."""
        try:
            doc = parse_run_parameters(raw)
        except CdrError:
            return  # the recorder counts and reports these; the others only look for the plant's
        if self._not_sent_by_me(PARAMETERS, raw, doc):
            return
        self.peer_parameters(document_group(doc), document_run(doc), doc["parameters"])
        if document_group(doc) != "plant":
            return
        run, plant = document_run(doc), str(doc["node"])
        if run in self._plants:
            return
        self._plants[run] = plant
        if self.run_id is None:
            self.adopt_run(run, plant)
        elif run != self.run_id:
            self.logger.warning(f"another run in this domain: plant {plant} (run '{run}'); this node takes part "
                                f"in run '{self.run_id}' only and ignores the other's messages")

    def peer_parameters(self, group: str, run: str, parameters: dict[str, Any]) -> None:
        """A ``run_parameters`` document of a node of ``group`` in run ``run`` (any run): unused here."""

    def adopt_run(self, run: str, plant: str) -> None:
        """Take part in run ``run`` (of ``plant``): publish the parameters, then handle the messages held."""
        pending = self.guard.adopt(run)
        self.logger.info(f"run '{run}' (of {plant})")
        self._publish_run_parameters()
        for handle, msg in pending:
            if not self.finished.done():
                handle(msg)

    def waiting_for_run(self) -> str:
        """'' once the run is known, else what the node waits for first."""
        return "" if self.run_id is not None else f"the plant's '{PARAMETERS}' (the run id), then "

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
                wanted = SCHEMA.resolve([(name, load_yaml(text))])[name]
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
        self._stop_pub.publish(String(data=stop_text(self.get_fully_qualified_name(), self.run_id or "", why)))
        self._stop_pub.wait_for_all_acked(Duration(seconds=1.0))

    def _on_stop(self, raw: bytes) -> None:
        try:
            doc = parse_stop(raw)
        except CdrError as exc:
            self.reject(STOP, "not a stop document", str(exc))
            return
        sender, run, why = doc["node"], doc["run"], doc["why"]
        if sender == self.get_fully_qualified_name() or self.finished.done() or STOP_REQUESTED.is_set():
            return  # our own, too late, or this process is being stopped by a signal as well
        if self.run_id is None and run:
            # Before the plant's run_parameters came (the plant may be gone already): the first run heard
            # of is this node's run, as the first plant heard of would be.
            self.fail(f"peer {sender} of run '{run}' stopped ({why}) before this node had the run id; stopping "
                      "too", cause=False)
            return
        if run != self.run_id:
            self.guard.count_foreign(STOP, f"a stop of run '{run}' from {sender}")
            return
        self.fail(f"peer {sender} stopped ({why}) before the end of the run; stopping too", cause=False)
        if self.passes_stops_on:
            self.passed_on = f"peer {sender} stopped ({why})"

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
        """``40000 steps of dt = 0.001 (law abc); run '…'; waiting for …; start-up timeout 30 s``."""
        cfg = self.cfg
        timeout = as_float(self.values["lockstep.startup_timeout"])
        run = f"run '{self.run_id}'" if self.run_id is not None else "run id from the plant"
        return (f"{cfg.steps} steps of dt = {cfg.dt:g} ({self.describe()}); {run}; waiting for "
                f"{self.waiting_for_run()}{self.watchdog.waiting_for()}; start-up timeout {timeout:g} s")

    def summary_line(self) -> str:
        """``done: 40000 steps in 12.3 s (3252 steps/s)``, timed from the node's creation."""
        wall = time.monotonic() - self._created
        return f"done: {self.cfg.steps} steps in {wall:.2f} s ({self.cfg.steps / wall:.0f} steps/s incl. start-up)"

    def loop_subscription(self, msg_class: type, topic: str, callback: Callable[[Any], None],
                          qos: QoSProfile = LOOP_QOS, raw: bool = True, attributed: bool = True,
                          on_foreign: Callable[[Any], None] | None = None) -> Subscription:
        """Subscribe to a topic on which the node hears one peer of its run (``RunGuard.subscribe``)."""
        return self.guard.subscribe(msg_class, topic, callback, qos, raw, attributed, on_foreign)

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
        """Count a rejected message; log the first of each kind (the loop does not advance on it).

        With a second publisher on ``topic`` the run stops, naming both (``RunGuard.after_rejection``).
        """
        key = f"'{topic}': {kind}"
        n = self.rejected.get(key, 0)
        self.rejected[key] = n + 1
        if n == 0:
            self.logger.warning(f"rejected a message on {key} ({detail}); "
                                      f"further ones of this kind are only counted")
        self.guard.after_rejection(topic)

    def peers_report(self) -> str:
        """Node-specific additions to the timeout message (none by default)."""
        return ""

    def apply_pending(self, k: int) -> bool:
        """Apply accepted run-time parameter changes before step k; True if any."""
        changes = self._changes.take()
        if not changes:
            return False
        for name, value in changes.items():
            self.logger.info(f"parameter '{name}' = {value!r} takes effect at step {k}")
        self._publish_document(self._changes_pub, parameter_change_text(self.get_fully_qualified_name(), k, changes,
                                                                         self.run_id or ""))
        self.values.update(changes)
        self.cfg = LoopConfig.from_values(self.values, whole=False)
        return True
