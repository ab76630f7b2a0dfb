# Figs 4-6 with the random disturbance d = [randn, randn]: standard deviation 1,
# a new sample every control period (sample time = dt = 0.001), seed 1.
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      noise_std: 1.0
      sample_time: 0.001
      seed: 1
