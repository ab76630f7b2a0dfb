# The paper's robustness claim on a distribution (gyro_montecarlo; run by `make run`).
# Each member: k_xx, k_yy, k_xy, d_xx, d_yy, d_xy of the true plant drawn independently within
# ±20 % of the nominal (the controller knows only the nominal), its own noise seed (d = randn per
# period, the paper's), ABC or Park, the gradient law or least squares, with or without the step
# of 100 at t = 20 (then with the robust term rho = 150, as Fig. 8). Horizon 40 (40,000 steps).
base: [../abc.yaml]
seed: 2026
members: 500
fixed:
  horizon: 40.0
  disturbance.noise_std: 1.0
  disturbance.step_time: 20.0
  variation.spring: 0.0          # the six coefficients are drawn one by one instead
  variation.damping: 0.0
  variation.coupling: 0.0
grid:
  law: [abc, park]
  estimator:
    - {label: gradient, estimator.method: gradient}
    - {label: least squares, estimator.method: least_squares, correction.gamma: [100.0, 100.0, 100.0]}
  disturbance:
    - {label: noise, disturbance.step_amplitude: [0.0, 0.0], robust.rho: 0.0}
    - {label: noise + step, disturbance.step_amplitude: [100.0, 100.0], robust.rho: 150.0}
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
  rms_e1_last_quarter_x: {max: 0.02}   # inside the 2 % settling band on average over the last quarter
  rms_e1_last_quarter_y: {max: 0.02}
  omega_error_rel: {abs_max: 0.05}     # Omega^_z within 5 % of the true rate at the end
