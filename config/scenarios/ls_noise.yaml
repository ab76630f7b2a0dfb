# The least-squares estimator (with the ABC correction it ships with) on the paper's noise,
# d = [randn, randn] per control period, seed 1: compare with fig04_abc_noise (the gradient law).
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      noise_std: 1.0
      sample_time: 0.001
      seed: 1
    correction:
      gamma: [100.0, 100.0, 100.0]
    estimator:
      method: least_squares
