"""The closed loop in numpy: the parameter schema, the run configuration, the pure loop, metrics.

Above the laws (it composes them), below everything ROS; no rclpy, rosbags or matplotlib.
"""
