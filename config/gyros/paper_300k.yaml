# The paper's device as a physical gyro: thermomechanical noise at 300 K, least squares with its
# rate output (10 ms memory). Use on top of config/abc.yaml:
#   gyro_simulate config/abc.yaml config/gyros/paper_300k.yaml --horizon 20000 --rate-out rate.csv
# Device: m = 1.8e-7 kg, d = 1.8e-6 N s/m (Q = 1,890 on x; 1,720 in the true plant), both axes driven at 1 um
# (6,170 and 5,110 rad/s); the true plant has +20 % damping (config/abc.yaml).
# Thermal ARW limit: 0.221 deg/sqrt(h) (docs/thermal.md).
/**:
  ros__parameters:
    noise:
      temperature: 300.0
    estimator:
      method: least_squares
      output_time: 10.0          # 10 ms: -3 dB at 15.9 Hz
    correction:
      gamma: [100.0, 100.0, 100.0]
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
