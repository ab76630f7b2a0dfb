# Figs 4-6: adaptive backstepping control, +20 % plant, no disturbance (= config/abc.yaml).
controller_node:
  ros__parameters:
    law: abc
