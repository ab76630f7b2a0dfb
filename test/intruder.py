"""A foreign node on a loop topic, as a careless user's (or a deliberate one's) would be.

intruder.py MODE    prints "up" once its publisher exists; from the loop's first /clock on, until killed:
  'state'               every 10 ms a plausible state (x = 0) stamped with the current sim time (read from /clock),
                        with the frame id a user's node would give it ('');
  'recorder/progress'   every 10 ms a huge progress (t = 10^6 s);
  'control'             a flood, as fast as it can, of stale controls stamped t = 0;
  'forger'              every 10 ms a plausible state stamped with the current sim time and the run id copied from
                        the loop's own 'state' (header.frame_id): what only DDS security can keep out.
"""

import sys

import rclpy
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gyro_sim.ros.cdr import encode_header, frame_id
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.topics import CONTROL_CODEC, STATE_CODEC, run_codecs


def main() -> None:
    mode = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("intruder")
    now: list[int] = []
    run: list[str] = []
    node.create_subscription(Clock, "/clock", lambda m: now.append(m.clock.sec * 10**9 + m.clock.nanosec), LOOP_QOS)
    if mode == "forger":
        node.create_subscription(JointState, "state", lambda raw: run.append(frame_id(raw) or ""), LOOP_QOS, raw=True)
    msg_class = {"state": JointState, "forger": JointState, "control": WrenchStamped}.get(mode, Header)
    pub = node.create_publisher(msg_class, "state" if mode == "forger" else mode, LOOP_QOS)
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
        else:
            pub.handle.publish_raw(encode_header(10**15, ""))

    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.01)
        if now:
            send()


if __name__ == "__main__":
    main()
