"""Pure numpy: the plant model, reference, propagator, disturbance, error signals, parameters.

Nothing here imports rclpy, rosbags or matplotlib.
"""
