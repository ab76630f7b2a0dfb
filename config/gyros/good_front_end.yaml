# The paper's device behind a good pick-off: 1e-14 m/sqrt(Hz) (a charge amplifier; 1.7e-14 is published)
# and a 20-bit ADC over +-2 um (1.6e-15 m/sqrt(Hz) of rounding at 1 MS/s). The loop sees the measured
# position only: the extended Kalman filter gives the law q^, dq^ and the estimates. Use on top of
# config/abc.yaml:
#   gyro_simulate config/abc.yaml config/gyros/good_front_end.yaml --horizon 10000 --rate-out rate.csv
# Law ftr behind it: config/ftr_pickoff.yaml after this file (ARW limit 0.170 deg/sqrt(h), measured 0.173).
# Datasheet (100 s, drift on; docs/datasheet_presets.json): ARW 1.07 deg/sqrt(h) (efficiency 0.97), bias
# instability < 7.36 deg/h. Perfect sensors: 0.221 deg/sqrt(h).
# ARW limit through the pick-off at 300 K: 1.04 deg/sqrt(h) (docs/electronics.md).
/**:
  ros__parameters:
    noise:
      temperature: 300.0
    estimator:
      method: kalman
      output_time: 10.0          # 10 ms of memory (the filter: -3 dB at 12.5 Hz, measured)
    correction:
      gamma: [100.0, 100.0, 100.0]   # the controller's correction: tracking as least squares' (7e-6, not 2e-3)
    readout:
      position_noise: 1.0e-14    # [m/sqrt(Hz)]
      bits: 20
      full_scale: 2.0e-6         # [m]
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
