# The paper's device behind a commercial pick-off: 1e-13 m/sqrt(Hz) of white readout noise (a
# transimpedance front end; MEMS readout chips reach 1e-13 to 1e-12) and a 16-bit ADC over +-2 um
# (2.5e-14 m/sqrt(Hz) of rounding at 1 MS/s). The loop sees the measured position only: the extended
# Kalman filter gives the law q^, dq^ and the estimates. Use on top of config/abc.yaml:
#   gyro_simulate config/abc.yaml config/gyros/commercial_front_end.yaml --horizon 10000 --rate-out rate.csv
# y's delay is 1 ns longer than x's, and not calibrated: -0.021 rad/s (-4,400 deg/h) of bias (law ftr,
# config/ftr_pickoff.yaml after this file: -11 deg/h). No flicker (readout.delay_flicker: 0). Datasheet
# (100 s, drift on; docs/datasheet_presets.json): ARW 10.3 deg/sqrt(h) (efficiency 1.00), bias instability
# < 74.4 deg/h. Perfect sensors: 0.221 deg/sqrt(h).
# ARW limit through the pick-off at 300 K: 10.3 deg/sqrt(h) (docs/electronics.md).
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
      position_noise: 1.0e-13    # [m/sqrt(Hz)]
      bits: 16
      full_scale: 2.0e-6         # [m]: the 1 um drive uses half of it
      delay: 1.0e-8              # [s]: 10 ns of group delay, calibrated (the filter undoes it)
      delay_mismatch: 1.0e-9     # [s]: y's 1 ns more, not calibrated
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
