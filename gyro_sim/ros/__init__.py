"""ROS 2 plumbing shared by every node: codec, topics, parameters, node base, watchdog, runtime.

``cdr`` and ``topics`` import no rclpy, so the offline tools can decode bags with them.
"""
