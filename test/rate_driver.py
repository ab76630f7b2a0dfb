"""Drive the gyroscope's true rate from another process: a profile on 'angular_rate_input'.

rate_driver.py PERIOD_NS COUNT    publishes COUNT samples, one every PERIOD_NS of sim time,
Ω_z = 10 + 5 sin(j / 3) rad/s, says "published", then stays until its
subscribers have them (docs/ros.md shows the same code).
rate_driver.py careless           what the plant must not take as it comes: a NaN, an inf, a
sample out of order and a repeated stamp before the run, then
during it a sample every 10 ms stamped 1 µs after the last,
so far behind the run that each is late (until the plant goes).

Either way it then leaves only when its stdin closes (at most 60 s later): the test closes it after its own
participants are deleted, so that no participant of the test's process is deleted while this one leaves.
"""

import math
import sys
import time

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def sample(stamp_ns: int, rate: float) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.vector.z = rate  # rad/s
    return msg


def careless(node, pub) -> None:
    for stamp, rate in ((0, 10.0), (2000, math.nan), (3000, math.inf), (5000, 12.0), (4000, 99.0), (5000, 13.0)):
        pub.publish(sample(stamp, rate))
    print("ready", flush=True)
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:  # the plant and the recorder
        rclpy.spin_once(node, timeout_sec=0.05)
    j = 6
    while pub.get_subscription_count() >= 2 and time.monotonic() < deadline:
        pub.publish(sample(j * 1000, 20.0 + 0.1 * j))
        j += 1
        time.sleep(0.01)


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("rate_driver")
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)  # late subscribers get every sample
    pub = node.create_publisher(Vector3Stamped, "angular_rate_input", qos)
    if sys.argv[1] == "careless":
        careless(node, pub)
        teardown(node)
    period_ns, count = int(sys.argv[1]), int(sys.argv[2])
    for j in range(count):
        pub.publish(sample(j * period_ns, 10.0 + 5.0 * math.sin(j / 3)))
    print("published", flush=True)
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:  # the plant and the recorder
        rclpy.spin_once(node, timeout_sec=0.05)
    pub.wait_for_all_acked()
    teardown(node)


def teardown(node) -> None:
    """Wait for stdin to close (60 s at most), destroy the node and shut down within 5 s, then exit 0.

    Deleting a participant can livelock in Fast DDS (eProsima/Fast-DDS#6513; the loop's nodes bound theirs the
    same way), in this process or in one whose participants are deleted as this one leaves: once the test's
    process spun 5 minutes after the careless driver had left mid-teardown, once the careless driver had not
    exited 60 s after the run. Hence the wait for the test's word and the bound on this teardown.
    """
    import os
    import threading

    released = threading.Thread(target=sys.stdin.read, daemon=True)
    released.start()
    released.join(60.0)

    def close() -> None:
        node.destroy_node()
        rclpy.try_shutdown()

    closing = threading.Thread(target=close, daemon=True)
    closing.start()
    closing.join(5.0)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
