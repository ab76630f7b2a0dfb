"""player_node: republishes a recorded run from a bag, as the CDR bytes it was recorded in.

Modes (``player.mode``): ``fast`` (as fast as possible), ``realtime`` (the recorded
sim-time spacing, scaled by ``player.rate``), ``lockstep`` (step by step: the
messages of step k go out once a consumer has answered step k − 1 on
``player.lockstep_topic``, so nothing is dropped). Topics keep their recorded
names; remap them with ROS rules (``-r state:=replay/state``). ``/clock`` is
replayed with the recorded sim time when it is among ``player.topics``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.publisher import Publisher
from std_msgs.msg import String

from gyro_sim.bag.reader import BagError, bag_namespace, loop_name, open_bag
from gyro_sim.core.parameters import ParameterError, Value, as_bool, as_float, as_int, as_str, as_strs
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError, stamp_ns
from gyro_sim.ros.messages import message_class
from gyro_sim.ros.parameters import declare_parameters
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import ProcessNode, main_for, raw_publisher
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import LOOP_TYPES, PARAMETERS, document_run, parse_run_parameters, run_parameters_text

FAST_BATCH = 32
STARTUP_TIMEOUT = 30.0
"""Wall time [s] to wait for the subscribers of the played topics."""

Message = tuple[int, str, bytes]
"""(stamp [ns], topic, CDR bytes) of one recorded message."""


class PlayerNode(ProcessNode):
    """Plays a bag; ``finished`` holds the exit code when it is done."""

    node_name = "player_node"

    def __init__(self, **kwargs: Any) -> None:
        """Open the bag and check it has the topics to play; raises ParameterError if not."""
        super().__init__(**kwargs)
        p = declare_parameters(self, SCHEMA, "player")
        self.values: dict[str, Value] = p
        self._mode = as_str(p["player.mode"])
        self._rate = as_float(p["player.rate"])
        topics = as_strs(p["player.topics"])
        self.messages, types, params = read_messages(Path(as_str(p["player.bag"])), topics,
                                                     as_float(p["player.start_time"]),
                                                     as_float(p["player.stop_time"]))
        self._publish: dict[str, tuple[Publisher, Any]] = {}
        for topic in topics:
            pub = self.create_publisher(message_class(types[topic]), topic, LOOP_QOS)
            self._publish[topic] = (pub, raw_publisher(pub))
        self._params_pub = self.create_publisher(String, PARAMETERS, LOOP_QOS)
        replaced = set(as_strs(p["player.replaced_nodes"]))
        for node, raw in params:
            if node not in replaced:
                self._params_pub.publish(raw)
        own = {s.name: p[s.name] for s in SCHEMA.for_group("player")}
        runs = {document_run(parse_run_parameters(raw)) for _, raw in params}
        self.run_id = runs.pop() if len(runs) == 1 else ""
        """The recorded run: its messages carry its id, and so does the player's run_parameters."""
        self._params_pub.publish(String(data=run_parameters_text(self.get_fully_qualified_name(), own, "player",
                                                                 self.run_id)))
        self.played: dict[str, int] = dict.fromkeys(topics, 0)
        self._next = 0
        self._waiting_since = time.monotonic()
        self._reply_sub = None
        if self._mode == "lockstep":
            reply = as_str(p["player.lockstep_topic"])
            msgtype = LOOP_TYPES.get(reply, "sensor_msgs/msg/JointState")
            self._reply_sub = self.create_subscription(message_class(msgtype), reply, self._on_reply, LOOP_QOS,
                                                       raw=True)
        self._timer = steady_timer(self, 0.001, self._tick)
        # said at once: with nothing subscribed it waited its 30 s without a word (issue 35)
        self.logger.info(f"{len(self.messages)} messages of {', '.join(topics)} from {p['player.bag']} "
                         f"({self._mode}); waiting for {as_int(p['player.subscribers'])} subscriber(s) of each"
                         + (f" and a publisher of '{as_str(p['player.lockstep_topic'])}'" if self._reply_sub else "")
                         + f" (start-up timeout {STARTUP_TIMEOUT:g} s)")
        self._started = False
        self._t0 = 0.0
        self._stamp0 = 0
        self._step_stamp = -1

    def _ready(self) -> bool:
        n = as_int(self.values["player.subscribers"])
        ok = all(pub.get_subscription_count() >= n for pub, _ in self._publish.values())
        if self._reply_sub is not None:
            ok = ok and self._reply_sub.get_publisher_count() >= 1
        return ok

    def _tick(self) -> None:
        if self.finished.done():
            return
        if not self._started:
            if not self._ready():
                if time.monotonic() - self._waiting_since > STARTUP_TIMEOUT:
                    n = as_int(self.values["player.subscribers"])
                    short = [f"'{t}' ({pub.get_subscription_count()} of {n})" for t, (pub, _) in self._publish.items()
                             if pub.get_subscription_count() < n]
                    self.fail(f"start-up timeout: after {STARTUP_TIMEOUT:g} s too few subscribers of "
                              f"{', '.join(short) or 'none'}" + ("" if self._reply_sub is None or
                                                                 self._reply_sub.get_publisher_count() else
                                                                 "; no publisher of the lockstep reply"))
                return
            self._started, self._t0 = True, time.monotonic()
            self._stamp0 = self.messages[0][0] if self.messages else 0
            if self._mode == "lockstep":
                self._play_step()
        elif self._next >= len(self.messages):  # done on the tick after the last publish
            self.logger.info(f"played {sum(self.played.values())} messages: {self.played}")
            self.finish()
            return
        mode = self._mode
        if mode == "fast":
            # A batch below the QoS depth per 1 ms tick: a consumer on the same executor keeps up.
            self._play_until(self._next + FAST_BATCH)
        elif mode == "realtime":
            due_ns = self._stamp0 + (time.monotonic() - self._t0) * self._rate * 1e9
            end = self._next
            while end < len(self.messages) and self.messages[end][0] <= due_ns:
                end += 1
            self._play_until(end)
        elif time.monotonic() - self._waiting_since > as_float(self.values["player.lockstep_timeout"]):
            self.fail(f"lockstep timeout: no reply on '{self.values['player.lockstep_topic']}' for the step "
                       f"at {self.messages[self._next - 1][0]} ns")

    def _play_until(self, end: int) -> None:
        for _, topic, raw in self.messages[self._next:end]:
            self._publish[topic][1](raw)
            self.played[topic] += 1
        self._next = min(end, len(self.messages))

    def _play_step(self) -> None:
        """Publish all messages of the next stamp (one step of the loop)."""
        if self._next >= len(self.messages):
            return
        stamp = self.messages[self._next][0]
        end = self._next
        while end < len(self.messages) and self.messages[end][0] == stamp:
            end += 1
        self._step_stamp = stamp
        self._play_until(end)
        self._waiting_since = time.monotonic()

    def _on_reply(self, raw: bytes) -> None:
        stamp = stamp_ns(raw)
        answered = stamp > self._step_stamp if as_bool(self.values["player.reply_ahead"]) else stamp >= self._step_stamp
        if self._started and not self.finished.done() and answered:
            self._play_step()

def read_messages(bag: Path, topics: list[str], start: float = 0.0,
                  stop: float = -1.0) -> tuple[list[Message], dict[str, str], list[tuple[str, bytes]]]:
    """Return ([(stamp_ns, topic, raw)] in bag order, {topic: msgtype}, [(node, run_parameters raw)]).

    Raises:
        ParameterError: if the bag is unreadable or lacks a topic, naming it and its type.
    """
    lo = int(round(start * 1e9))
    hi = None if stop < 0 else int(round(stop * 1e9))
    messages: list[Message] = []
    params: list[tuple[str, bytes]] = []
    try:
        with open_bag(bag) as reader:
            ns = bag_namespace(c.topic for c in reader.connections)
            name = {c.id: loop_name(c.topic, ns) for c in reader.connections}  # played in the player's namespace
            types = {name[c.id]: c.msgtype for c in reader.connections}
            for topic in topics:
                if topic not in types:
                    want = f" ({LOOP_TYPES[topic]})" if topic in LOOP_TYPES else ""
                    raise ParameterError(f"bag {bag} has no topic '{topic}'{want}, which is to be played; "
                                         f"topics in the bag: {sorted(types)}")
                if topic in LOOP_TYPES and types[topic] != LOOP_TYPES[topic]:
                    raise ParameterError(f"bag {bag}: topic '{topic}' has type {types[topic]}, "
                                         f"the loop needs {LOOP_TYPES[topic]}")
            wanted = [c for c in reader.connections if name[c.id] in topics or name[c.id] == PARAMETERS]
            for conn, stamp, data in reader.messages(connections=wanted):
                if name[conn.id] == PARAMETERS:
                    params.append((parse_run_parameters(bytes(data))["node"], bytes(data)))
                elif stamp >= lo and (hi is None or stamp <= hi):
                    messages.append((stamp, name[conn.id], bytes(data)))
    except (BagError, CdrError) as exc:
        raise ParameterError(f"parameter 'player.bag': {exc}") from None
    return messages, types, params


def main(args: Sequence[str] | None = None) -> int:
    """Run the player in its own process."""
    return main_for(PlayerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
