# Figs 9-11: Park's model-reference adaptive controller (ref. [2], NOTES.md form) on the same
# plant, uncertainties and random disturbance as fig04_abc_noise.yaml. Gains like for like:
# lambda = c1 = 20 I, K_v = c2 = 20 I, the same gammas and initial estimates.
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    disturbance:
      noise_std: 1.0
      sample_time: 0.001
      seed: 1
    law: park
