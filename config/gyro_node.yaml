# gyro_node as a robot's gyro: the industry's loop (drive PLL + AGC, force-to-rebalance; config/ftr.yaml)
# on the paper's device at 300 K, 'imu' at 400 Hz, the robot at rest until its ground truth says otherwise.
# Load it after config/abc.yaml and config/ftr.yaml:
#   .venv/lib/gyro_loop/gyro_node --ros-args --params-file config/abc.yaml --params-file config/ftr.yaml \
#       --params-file config/gyro_node.yaml -p gyro.truth_topic:=/ground_truth -p gyro.truth_type:=imu
# One axis: capacity ~2.5-4.5 x real time on 2 cores; the triad ("gyro.axes:=['x', 'y', 'z']") ~1.0-1.7
# (docs/ros.md). Its rate output: 1 sigma ~1.8e-4 rad/s at 400 Hz (the scatter 1.7e-4), a zero-rate output of
# +0.15-0.20 rad/s (its bias on this device: +20 % damping, unknown to the loop) and
# an ARW of 0.091 deg/sqrt(h) against the thermal limit 0.0857 (docs/ftr.md).
/**:
  ros__parameters:
    noise:
      temperature: 300.0
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
    physical:
      omega_z: 0.0               # [rad/s] before the first ground-truth sample (or the profile's offset)
    imu:
      rate: 400.0                # [Hz]
