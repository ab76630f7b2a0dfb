# The paper's device with its modes matched (k_yy = k_xx) and its quadrature trimmed (k_xy = 0), behind a
# commercial-grade pick-off: 1e-13 m/sqrt(Hz) and a 20-bit ADC over +-2 um, run by law ftr on the Kalman
# filter (its rate: D_xy held at the nominal, so the zero-rate output (d_xy - d0_xy)/2 = 0.2 rad/s stays).
# Matching puts the Coriolis response on the sense resonance, Q times above the pick-off noise: the
# readout that costs the mode-split device 0.74 deg/sqrt(h) costs this one almost nothing. Use on its own:
#   gyro_simulate config/abc.yaml config/gyros/mode_matched.yaml --horizon 10000 --rate-out rate.csv
# Measured at 10 rad/s (10 s, 300 K, docs/electronics.md): ARW 0.0795 deg/sqrt(h) at 1 kHz, 0.0891 at 100 Hz.
# At rest FTR holds y at zero and nothing identifies K_yy, which a matched device reads the rate through:
# kalman.matched_modes ties K_yy's prior error to K_xx's (six 10 s runs at rest 0.074-0.091; without it
# 0.088-0.172). Datasheet (100 s at rest, drift 0.1 K on; docs/datasheet_presets.json): ARW 0.0856
# deg/sqrt(h) (efficiency 1.00), bias instability 8.9 deg/h (the zero-rate output's drift).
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
    kalman:
      matched_modes: true        # K_yy's prior error is K_xx's: the drive identifies both (at rest FTR cannot)
    readout:
      position_noise: 1.0e-13    # [m/sqrt(Hz)]
      bits: 20
      full_scale: 2.0e-6         # [m]
    disturbance:
      noise_std: 0.0             # no held randn: the thermal force is the noise
