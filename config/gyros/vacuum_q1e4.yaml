# A vacuum-packaged version of the paper's device: the damping 5.3x lower (Q = 10,000 on x, 9,110 in the
# +20 % true plant:
# d = m w_x / Q = 1.8e-7 kg * 18,850 rad/s / 1e4 = 3.4e-7 N s/m), everything else as paper_300k.yaml.
# The thermal force noise scales with d, so the ARW limit with sqrt(d): 0.0960 deg/sqrt(h).
#   gyro_simulate config/abc.yaml config/gyros/vacuum_q1e4.yaml --horizon 20000 --rate-out rate.csv
/**:
  ros__parameters:
    physical:
      d_xx: 3.4e-7
      d_yy: 3.4e-7
      d_xy: 6.8e-8               # the paper's d_xy / d_xx = 0.2
    noise:
      temperature: 300.0
    estimator:
      method: least_squares
      output_time: 10.0
    correction:
      gamma: [100.0, 100.0, 100.0]
    disturbance:
      noise_std: 0.0
