# Adaptive backstepping control (ABC), paper section 5, undisturbed: Figs 4-6.
# Units are non-dimensional (time in 1/omega0 = 1 ms, length in q0 = 1 um) unless stated.
# One '/**' block for every node (each declares and reads its own parameters): a -p given after
# --params-file overrides any of it. rcl gives a node's own block (plant_node: ...) precedence over
# -p, a wildcard block not, so the shipped defaults stay in the wildcard block.
/**:
  ros__parameters:
    dt: 0.001                    # control period h
    horizon: 40.0                # run length T; steps = T/dt
    reference:
      amplitude: [1.0, 1.0]
      frequency: [6.17, 5.11]
      phase: [0.0, 0.0]
    gains:
      c1: [20.0, 0.0, 0.0, 20.0]
      c2: [20.0, 0.0, 0.0, 20.0]   # controller
    physical:                    # SI units; the paper's values
      mass: 1.8e-7
      k_xx: 63.955
      k_yy: 95.92
      k_xy: 12.776
      d_xx: 1.8e-6
      d_yy: 1.8e-6
      d_xy: 3.6e-7
      q0: 1.0e-6
      omega0: 1000.0
      omega_z: 10.0
    # plant_node
    variation:                   # the true plant is +20 % off the nominal one
      spring: 0.2
      damping: 0.2
      coupling: 0.2
    initial:
      position: [0.0, 0.0]
      velocity: [0.0, 0.0]
    substeps: 1
    disturbance:
      noise_std: 0.0
      step_amplitude: [0.0, 0.0]
    # controller_node
    law: abc
    robust:
      rho: 0.0
      boundary_layer: 0.0
    # estimator_node
    adaptation:
      gamma_d: 100.0
      gamma_k: 100.0
      gamma_omega: 100.0
    initial_estimate:
      scale: 1.0                 # start from the nominal D0, K0
      omega_z: 0.0               # and from a zero angular rate
