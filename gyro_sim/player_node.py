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
from pathlib import Path

import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

from gyro_sim.analysis import BagError, parameters_doc
from gyro_sim.base_node import LOOP_QOS, main_for, raw_publisher
from gyro_sim.cdr import stamp_ns
from gyro_sim.parameters import ParameterError
from gyro_sim.ros_types import message_class
from gyro_sim.topics import LOOP_TOPICS, PARAMETERS

FAST_BATCH = 32

PLAYER_PARAMETERS = {
    "player.bag": ("", "bag directory to play"),
    "player.mode": ("lockstep", "fast, realtime or lockstep"),
    "player.rate": (1.0, "realtime mode: sim seconds per wall second"),
    "player.topics": (["state", "estimates", "control", "/clock"], "recorded topics to play"),
    "player.start_time": (0.0, "first sim time to play [s]"),
    "player.stop_time": (-1.0, "last sim time to play [s]; < 0: to the end"),
    "player.lockstep_topic": ("estimates", "lockstep mode: the consumer's reply topic"),
    "player.lockstep_timeout": (10.0, "lockstep mode: wall time [s] to wait for a reply"),
    "player.reply_ahead": (True, "lockstep mode: the reply to step k is stamped after t_k (the estimator "
                                 "answers x_k with θ_(k+1)); False: stamped t_k (a controller's u_k)"),
    "player.subscribers": (1, "subscribers each played topic must have before the first message"),
    "player.replaced_nodes": (["/estimator_node", "/recorder_node"],
                              "nodes whose recorded run_parameters are not replayed (they run anew)"),
}


class PlayerNode(Node):
    """Plays a bag; ``finished`` holds the exit code when it is done."""

    node_name = "player_node"

    def __init__(self, **kwargs) -> None:
        """Open the bag and check it has the topics to play; raises ParameterError if not."""
        super().__init__(self.node_name, **kwargs)
        self.finished = Future()
        p = {name: self.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True)).value
             for name, (default, text) in PLAYER_PARAMETERS.items()}
        self.values = p
        mode = p["player.mode"]
        if mode not in ("fast", "realtime", "lockstep"):
            raise ParameterError(f"parameter 'player.mode' = {mode!r}; allowed: 'fast', 'realtime', 'lockstep'")
        if not p["player.rate"] > 0.0:
            raise ParameterError(f"parameter 'player.rate' = {p['player.rate']!r}; allowed: > 0")
        self.messages, types, params = read_messages(Path(p["player.bag"]), list(p["player.topics"]),
                                                     p["player.start_time"], p["player.stop_time"])
        self._publish = {}
        for topic in p["player.topics"]:
            pub = self.create_publisher(message_class(types[topic]), topic, LOOP_QOS)
            self._publish[topic] = (pub, raw_publisher(pub))
        self._params_pub = self.create_publisher(String, PARAMETERS, LOOP_QOS)
        replaced = set(p["player.replaced_nodes"])
        for raw in params:
            if parameters_doc(raw)["node"] not in replaced:
                self._params_pub.publish(raw)
        self._params_pub.publish(String(data=yaml.safe_dump({"node": self.get_fully_qualified_name(),
                                                            "parameters": dict(p)})))
        self.played: dict[str, int] = {t: 0 for t in p["player.topics"]}
        self._next = 0
        self._waiting_since = time.monotonic()
        if mode == "lockstep":
            reply = p["player.lockstep_topic"]
            msgtype = next((t.msgtype for t in LOOP_TOPICS if t.name == reply), "sensor_msgs/msg/JointState")
            self._reply_sub = self.create_subscription(message_class(msgtype), reply, self._on_reply, LOOP_QOS,
                                                       raw=True)
        self._timer = self.create_timer(0.001, self._tick)
        self._started = False
        self._t0 = 0.0
        self._step_stamp = -1

    def _ready(self) -> bool:
        n = self.values["player.subscribers"]
        ok = all(pub.get_subscription_count() >= n for pub, _ in self._publish.values())
        if self.values["player.mode"] == "lockstep":
            ok = ok and self._reply_sub.get_publisher_count() >= 1
        return ok

    def _tick(self) -> None:
        if self.finished.done():
            return
        if not self._started:
            if not self._ready():
                if time.monotonic() - self._waiting_since > 30.0:
                    self._fail("no subscribers for the played topics after 30 s")
                return
            self._started, self._t0 = True, time.monotonic()
            self._stamp0 = self.messages[0][0] if self.messages else 0
            if self.values["player.mode"] == "lockstep":
                self._play_step()
        elif self._next >= len(self.messages):  # done on the tick after the last publish
            self.get_logger().info(f"played {sum(self.played.values())} messages: {self.played}")
            self.finished.set_result(0)
            return
        mode = self.values["player.mode"]
        if mode == "fast":
            # A batch below the QoS depth per 1 ms tick: a consumer on the same executor keeps up.
            self._play_until(self._next + FAST_BATCH)
        elif mode == "realtime":
            due_ns = self._stamp0 + (time.monotonic() - self._t0) * self.values["player.rate"] * 1e9
            end = self._next
            while end < len(self.messages) and self.messages[end][0] <= due_ns:
                end += 1
            self._play_until(end)
        elif time.monotonic() - self._waiting_since > self.values["player.lockstep_timeout"]:
            self._fail(f"lockstep timeout: no reply on '{self.values['player.lockstep_topic']}' for the step "
                       f"at {self.messages[self._next - 1][0]} ns")

    def _play_until(self, end: int) -> None:
        for stamp, topic, raw in self.messages[self._next:end]:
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
        answered = stamp > self._step_stamp if self.values["player.reply_ahead"] else stamp >= self._step_stamp
        if self._started and not self.finished.done() and answered:
            self._play_step()

    def _fail(self, message: str) -> None:
        self.get_logger().error(message)
        self.finished.set_result(1)


def read_messages(bag: Path, topics: list[str], start: float = 0.0, stop: float = -1.0):
    """Return ([(stamp_ns, topic, raw)] in bag order, {topic: msgtype}, [run_parameters raw]).

    Raises:
        ParameterError: if the bag is unreadable or lacks a topic, naming it and its type.
    """
    from gyro_sim.analysis import open_bag

    expected = {t.name: t.msgtype for t in LOOP_TOPICS}
    lo = int(round(start * 1e9))
    hi = None if stop < 0 else int(round(stop * 1e9))
    messages, params = [], []
    try:
        with open_bag(bag) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            for topic in topics:
                if topic not in types:
                    want = f" ({expected[topic]})" if topic in expected else ""
                    raise ParameterError(f"bag {bag} has no topic '{topic}'{want}, which is to be played; "
                                         f"topics in the bag: {sorted(types)}")
                if topic in expected and types[topic] != expected[topic]:
                    raise ParameterError(f"bag {bag}: topic '{topic}' has type {types[topic]}, "
                                         f"the loop needs {expected[topic]}")
            wanted = [c for c in reader.connections if c.topic in topics or c.topic == PARAMETERS]
            for conn, stamp, data in reader.messages(connections=wanted):
                if conn.topic == PARAMETERS:
                    params.append(bytes(data))
                elif stamp >= lo and (hi is None or stamp <= hi):
                    messages.append((stamp, conn.topic, bytes(data)))
    except BagError as exc:
        raise ParameterError(f"parameter 'player.bag': {exc}") from None
    return messages, types, params

def main(args=None) -> int:
    """Run the player in its own process."""
    return main_for(PlayerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
