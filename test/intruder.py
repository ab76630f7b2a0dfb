"""A foreign node on a loop topic, as a careless user's (or a deliberate one's) would be.

intruder.py MODE    prints "up" once its publisher exists; from the loop's first /clock on, until killed:
  'state'               every 10 ms a plausible state (x = 0) stamped with the current sim time (read from /clock),
                        with the frame id a user's node would give it ('');
  'recorder/progress'   every 10 ms a huge progress (t = 10^6 s);
  'control'             a flood, as fast as it can, of stale controls stamped t = 0;
  'forger'              every 10 ms a plausible state stamped with the current sim time and the run id copied from
                        the loop's own 'state' (header.frame_id): what only DDS security can keep out;
  'progress-forger'     after 100 steps, every 10 ms a plausible 'recorder/progress' with the run id copied: the
                        sim time, rounded down to the recorder's 16 steps (ahead of the recorder, which lags);
  'documents'           once, after 100 steps, with the run id copied: a 'run_parameters' of a controller
                        /park_node (law park);
  'change-forger'       once, after 100 steps, with the run id copied: a 'parameter_changes' naming
                        /controller_node (rho = 0).
"""

import sys

import rclpy
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from gyro_sim.ros.cdr import encode_header, frame_id
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.topics import CONTROL_CODEC, STATE_CODEC, parameter_change_text, run_codecs, run_parameters_text


def main() -> None:
    mode = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("intruder")
    now: list[int] = []
    run: list[str] = []
    node.create_subscription(Clock, "/clock", lambda m: now.append(m.clock.sec * 10**9 + m.clock.nanosec), LOOP_QOS)
    if mode in ("forger", "progress-forger", "documents", "change-forger"):
        node.create_subscription(JointState, "state", lambda raw: run.append(frame_id(raw) or ""), LOOP_QOS, raw=True)
    msg_class = {"state": JointState, "forger": JointState, "control": WrenchStamped}.get(mode, Header)
    topic = {"forger": "state", "progress-forger": "recorder/progress", "documents": "run_parameters",
             "change-forger": "parameter_changes"}.get(mode, mode)
    if mode in ("documents", "change-forger"):
        msg_class = String
    sent = []
    pub = node.create_publisher(msg_class, topic, LOOP_QOS)
    stale = CONTROL_CODEC.encode(0, [1.0, 1.0])
    print("up", flush=True)  # the test starts the loop once the intruder is there

    def send() -> None:
        if mode == "control":
            for _ in range(100):  # ~100 messages per 10 ms slice: a flood
                pub.handle.publish_raw(stale)
        elif mode == "state":
            pub.handle.publish_raw(STATE_CODEC.encode(now[-1], [0.0, 0.0, 0.0, 0.0]))
        elif mode == "forger":
            if run:
                pub.handle.publish_raw(run_codecs(run[-1]).state.encode(now[-1], [0.0, 0.0, 0.0, 0.0]))
        elif mode in ("documents", "change-forger"):
            if run and not sent and now[-1] >= 100_000:  # after 100 steps: the bag has some
                text = (run_parameters_text("/park_node", {"law": "park"}, "controller", run[-1]) if mode == "documents"
                        else parameter_change_text("/controller_node", 100, {"robust.rho": 0.0}, run[-1]))
                pub.publish(String(data=text))
                sent.append(text)
        elif mode == "progress-forger":
            if run and now[-1] >= 100_000:  # after 100 steps: the bag has some
                pub.handle.publish_raw(encode_header(now[-1] // 16_000 * 16_000, run[-1]))  # 16 steps of 1 µs
        else:
            pub.handle.publish_raw(encode_header(10**15, ""))

    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.01)
        if now:
            send()


if __name__ == "__main__":
    main()
