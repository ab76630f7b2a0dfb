# Figs 4-6: adaptive backstepping control, +20 % plant, no disturbance (= config/abc.yaml).
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    law: abc
