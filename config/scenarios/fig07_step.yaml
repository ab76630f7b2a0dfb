# Fig 7: ABC without the robust term (rho = 0); a step of 100 on both axes from t = 20.
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      step_amplitude: [100.0, 100.0]
      step_time: 20.0
    robust:
      rho: 0.0
