# The least-squares estimator under the step of Fig 8 (100 at t = 20, plain rho sgn(e2), rho = 150):
# the step is one constant unknown more, and the chatter of sgn is a known input (u is measured).
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      step_amplitude: [100.0, 100.0]
      step_time: 20.0
    correction:
      gamma: [100.0, 100.0, 100.0]
    robust:
      rho: 150.0
      boundary_layer: 0.0
    estimator:
      method: least_squares
