# Fig 3: the "dull" controller, eq. (15) with the nominal D0, K0, Omega0 and no adaptation,
# on the +20 % plant, no disturbance. Layered on config/abc.yaml.
# One '/**' block: a -p given after --params-file overrides any of it (rcl gives a node's own block
# precedence over -p, a wildcard block not).
/**:
  ros__parameters:
    law: dull
