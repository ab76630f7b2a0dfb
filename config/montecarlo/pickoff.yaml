# The loops behind a pick-off on the loops study's distribution of devices (gyro_montecarlo; issue 33):
# ABC + least squares and FTR + the demodulator on the exact state against each on the extended Kalman
# filter on the measured position at 1e-14 and 1e-13 m/sqrt(Hz) (FTR: config/ftr_pickoff.yaml's loop, its
# D^_xy held at the nominal, so its zero-rate output (d_xy - d0_xy)/2 counts against the 1 %). Each member: k_xx, k_yy, k_xy, d_xx, d_yy, d_xy of the true plant drawn
# within +-20 % of the nominal (every loop, and the filter's start, knows only the nominal), thermal
# noise at 300 K with its own seed, 10 rad/s, 150 ms.
base: [../abc.yaml]
seed: 2026
members: 200
fixed:
  horizon: 150.0
  noise.temperature: 300.0
  variation.spring: 0.0          # the six coefficients are drawn one by one instead
  variation.damping: 0.0
  variation.coupling: 0.0
grid:
  loop:
    - {label: ABC + least squares (exact state), estimator.method: least_squares, correction.gamma: [100.0, 100.0, 100.0]}
    - {label: ABC Kalman 1e-14, estimator.method: kalman, readout.position_noise: 1.0e-14, correction.gamma: [100.0, 100.0, 100.0]}
    - {label: ABC Kalman 1e-13, estimator.method: kalman, readout.position_noise: 1.0e-13, correction.gamma: [100.0, 100.0, 100.0]}
    - {label: FTR (exact state), law: ftr, estimator.method: demodulator}
    - {label: FTR Kalman 1e-14, law: ftr, estimator.method: kalman, readout.position_noise: 1.0e-14}
    - {label: FTR Kalman 1e-13, law: ftr, estimator.method: kalman, readout.position_noise: 1.0e-13}
draw:
  variation.k_xx: {uniform: [-0.2, 0.2]}
  variation.k_yy: {uniform: [-0.2, 0.2]}
  variation.k_xy: {uniform: [-0.2, 0.2]}
  variation.d_xx: {uniform: [-0.2, 0.2]}
  variation.d_yy: {uniform: [-0.2, 0.2]}
  variation.d_xy: {uniform: [-0.2, 0.2]}
  disturbance.seed: {integers: [0, 2147483647]}
criteria:
  diverged: {max: 0.0}
  omega_error_rel: {abs_max: 0.01}     # Omega^_z within 1 % of the true rate at the end
