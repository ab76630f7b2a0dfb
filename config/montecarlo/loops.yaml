# The paper's loop against the industry's on one distribution of devices (gyro_montecarlo; issue 21):
# ABC + the gradient law, ABC + least squares, and force-to-rebalance (law ftr + the demodulator).
# Each member: k_xx, k_yy, k_xy, d_xx, d_yy, d_xy of the true plant drawn independently within
# ±20 % of the nominal (every loop knows only the nominal), thermal noise at 300 K with its own seed,
# 10 rad/s. Horizon 150 ms: FTR locks from rest in ~6 ms and its output's 10 ms memory forgets the
# start by then. Success is about the rate alone: the tracking error of a reference that FTR does not
# follow says nothing of it.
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
    - {label: ABC + gradient, estimator.method: gradient}
    - {label: ABC + least squares, estimator.method: least_squares, correction.gamma: [100.0, 100.0, 100.0]}
    - {label: FTR, law: ftr, estimator.method: demodulator}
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
