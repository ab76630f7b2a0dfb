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
      gamma: [100.0, 100.0, 100.0]
    disturbance:
      noise_std: 0.0
