# The paper's device driven at 5 um on both axes instead of 1 um: the Coriolis force, and so the
# information on the rate, grows with the drive velocity A w; the ARW limit falls 5x. The control
# force grows 5x too (peak |u| in the run summary).
# Thermal ARW limit: 0.0442 deg/sqrt(h).
#   gyro_simulate config/abc.yaml config/gyros/large_drive.yaml --horizon 20000 --rate-out rate.csv
/**:
  ros__parameters:
    reference:
      amplitude: [5.0, 5.0]      # units of q0 = 1 um
    noise:
      temperature: 300.0
    estimator:
      method: least_squares
      output_time: 10.0
    correction:
      gamma: [4.0, 4.0, 4.0]     # 100 / 5^2: the correction's gradient law scales with q_dot^2 (explicit
                                 # Euler at dt = 0.001 diverged within 30 steps with 100 at 2 um)
    disturbance:
      noise_std: 0.0
