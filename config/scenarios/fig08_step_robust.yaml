# Fig 8: the same step, with the paper's plain robust term -rho sgn(e2), rho = 150 > |d| = 100
# (the proof needs rho >= ||d_f||). Set boundary_layer > 0 for sat(e2/phi) instead.
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      step_amplitude: [100.0, 100.0]
      step_time: 20.0
    robust:
      rho: 150.0
      boundary_layer: 0.0
