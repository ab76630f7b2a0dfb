"""A foreign node on a loop topic, as a careless user's would be.

intruder.py TOPIC DELAY_S    after DELAY_S publishes, every 10 ms for 20 s, a plausible message on
TOPIC ('state': x = 0 stamped at the current sim time read from /clock; 'recorder/progress': a huge count;
'control': a flood, as fast as it can, of stale controls stamped t = 0).
"""

import sys
import time

import rclpy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64

from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.topics import STATE_CODEC


def main() -> None:
    topic, delay = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("intruder")
    now = [0]
    node.create_subscription(Clock, "/clock", lambda m: now.__setitem__(0, m.clock.sec * 10**9 + m.clock.nanosec),
                             LOOP_QOS)
    if topic == "control":
        from geometry_msgs.msg import WrenchStamped

        from gyro_sim.ros.topics import CONTROL_CODEC

        pub = node.create_publisher(WrenchStamped, "control", LOOP_QOS)
        stale = CONTROL_CODEC.encode(0, [1.0, 1.0])

        def send() -> None:
            for _ in range(100):  # ~100 messages per 10 ms slice: a flood
                pub.handle.publish_raw(stale)
    elif topic == "state":
        pub = node.create_publisher(JointState, "state", LOOP_QOS)

        def send() -> None:
            pub.handle.publish_raw(STATE_CODEC.encode(now[0], [0.0, 0.0, 0.0, 0.0]))
    else:
        pub = node.create_publisher(UInt64, topic, LOOP_QOS)

        def send() -> None:
            pub.publish(UInt64(data=10**12))
    start = time.monotonic()
    while time.monotonic() - start < delay:
        rclpy.spin_once(node, timeout_sec=0.01)
    end = time.monotonic() + 20.0
    while time.monotonic() < end:
        send()
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
