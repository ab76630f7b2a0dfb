# Fig 7: ABC without the robust term (rho = 0); a step of 100 on both axes from t = 20.
plant_node:
  ros__parameters:
    disturbance:
      step_amplitude: [100.0, 100.0]
      step_time: 20.0
controller_node:
  ros__parameters:
    robust:
      rho: 0.0
