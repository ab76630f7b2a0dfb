# The industry's loop behind a pick-off: law ftr on the extended Kalman filter's q^, dq^ (the demodulator
# needs the exact state), the rate the filter's Omega^_z with D_xy held at the nominal, as the demodulator
# holds it (gyro_sim/loop/kalman.py). An overlay after a front-end preset of config/gyros/:
#   gyro_simulate config/abc.yaml config/gyros/good_front_end.yaml config/ftr_pickoff.yaml --horizon 10000
# ARW limit through the pick-off at 300 K: good_front_end 0.170 deg/sqrt(h), commercial_front_end 0.74
# (perfect sensors: 0.0857); measured: docs/electronics.md.
/**:
  ros__parameters:
    law: ftr
    estimator:
      method: kalman
    correction:
      gamma: [0.0, 0.0, 0.0]     # law ftr uses none (the front-end presets set abc's)
