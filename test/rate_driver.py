"""Drive the gyroscope's true rate from another process: a profile on 'angular_rate_input'.

rate_driver.py PERIOD_NS COUNT    publishes COUNT samples, one every PERIOD_NS of sim time,
Ω_z = 10 + 5 sin(j / 3) rad/s, then stays until its
subscribers have them (the README shows the same code).
"""

import math
import sys
import time

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def main() -> None:
    period_ns, count = int(sys.argv[1]), int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("rate_driver")
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)  # late subscribers get every sample
    pub = node.create_publisher(Vector3Stamped, "angular_rate_input", qos)
    for j in range(count):
        msg = Vector3Stamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(j * period_ns, 10**9)
        msg.vector.z = 10.0 + 5.0 * math.sin(j / 3)  # rad/s
        pub.publish(msg)
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:  # the plant and the recorder
        rclpy.spin_once(node, timeout_sec=0.05)
    pub.wait_for_all_acked()
    time.sleep(float(sys.argv[3]) if len(sys.argv) > 3 else 1.0)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
