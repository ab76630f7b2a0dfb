# The paper's device behind a commercial pick-off: 1e-13 m/sqrt(Hz) of white readout noise (a
# transimpedance front end; MEMS readout chips reach 1e-13 to 1e-12) and a 16-bit ADC over +-2 um
# (2.5e-14 m/sqrt(Hz) of rounding at 1 MS/s). The loop sees the measured position only: the extended
# Kalman filter gives the law q^, dq^ and the estimates. Use on top of config/abc.yaml:
#   gyro_simulate config/abc.yaml config/gyros/commercial_front_end.yaml --horizon 10000 --rate-out rate.csv
# Not modelled yet (docs/electronics.md): the x/y delay mismatch (1 ns ~ 4,400 deg/h of bias for least
# squares), flicker. Perfect sensors: 0.221 deg/sqrt(h).
# ARW limit through the pick-off at 300 K: 10.3 deg/sqrt(h) (docs/electronics.md).
/**:
  ros__parameters:
    noise:
      temperature: 300.0
    estimator:
      method: kalman
      output_time: 10.0          # 10 ms: -3 dB at 15.9 Hz
    readout:
      position_noise: 1.0e-13    # [m/sqrt(Hz)]
      bits: 16
      full_scale: 2.0e-6         # [m]: the 1 um drive uses half of it
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
