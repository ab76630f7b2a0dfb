# The least-squares estimator (with the ABC correction it ships with) on the paper's noise,
# d = [randn, randn] per control period, seed 1: compare with fig04_abc_noise (the gradient law).
plant_node:
  ros__parameters:
    disturbance:
      noise_std: 1.0
      sample_time: 0.001
      seed: 1
controller_node:
  ros__parameters:
    correction:
      gamma: [100.0, 100.0, 100.0]
estimator_node:
  ros__parameters:
    estimator:
      method: least_squares
