# The paper's device with its modes matched (k_yy = k_xx) and its quadrature trimmed (k_xy = 0), behind a
# commercial-grade pick-off: 1e-13 m/sqrt(Hz) and a 20-bit ADC over +-2 um, run by law ftr on the Kalman
# filter (its rate: D_xy held at the nominal, so the zero-rate output (d_xy - d0_xy)/2 = 0.2 rad/s stays).
# Matching puts the Coriolis response on the sense resonance, Q times above the pick-off noise: the
# readout that costs the mode-split device 0.74 deg/sqrt(h) costs this one almost nothing. Use on its own:
#   gyro_simulate config/abc.yaml config/gyros/mode_matched.yaml --horizon 10000 --rate-out rate.csv
# Measured at 10 rad/s (10 s, 300 K, docs/electronics.md): ARW 0.0795 deg/sqrt(h) at 1 kHz, 0.0891 at 100 Hz.
# Not at rest: its datasheet (100 s at rest, drift 0.1 K on; docs/datasheet_presets.json) reads ARW 0.246
# deg/sqrt(h) (efficiency 0.35); six 10 s runs at rest 0.088-0.172. FTR holds y at zero, so at rest nothing
# identifies K_yy (the filter's is 1-5 % off), and a matched device reads the rate through its sense
# resonance (docs/electronics.md). The mode-split presets do not show it.
# Perfect sensors: 0.0857 deg/sqrt(h).
# ARW limit through the pick-off at 300 K: 0.0858 deg/sqrt(h).
/**:
  ros__parameters:
    physical:
      k_yy: 63.955               # = k_xx [N/m]: the modes matched
      k_xy: 0.0                  # the quadrature trimmed
    noise:
      temperature: 300.0
    law: ftr
    estimator:
      method: kalman
    readout:
      position_noise: 1.0e-13    # [m/sqrt(Hz)]
      bits: 20
      full_scale: 2.0e-6         # [m]
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
