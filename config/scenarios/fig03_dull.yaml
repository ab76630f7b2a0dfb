# Fig 3: the "dull" controller, eq. (15) with the nominal D0, K0, Omega0 and no adaptation,
# on the +20 % plant, no disturbance. Layered on config/abc.yaml.
controller_node:
  ros__parameters:
    law: dull
