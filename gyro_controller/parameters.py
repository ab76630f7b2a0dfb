"""The controller node's parameters (group ``controller``)."""

from __future__ import annotations

from gyro_controller.laws import CONTROL_LAWS
from gyro_sim.core.parameters import ParameterSpec, symmetric_pd

CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("law", "controller", "abc", "control law", choices=tuple(CONTROL_LAWS)),
    symmetric_pd("gains.c2", "controller", "c2 of the second step (Park's K_v), row-major 2x2", read_only=False),
    ParameterSpec("robust.rho", "controller", 0.0, "robust gain rho of -rho sgn(e2); 0 = off",
                  minimum=0.0, read_only=False),
    ParameterSpec("hold_compensation", "controller", False,
                  "law abc only: solve the held u_k on the model's sampled-data step so that e2 at t_(k+1) is "
                  "where ABC's continuous error dynamics put it (removes the zero-order hold's half-period lag)",
                  read_only=False),
    ParameterSpec("robust.boundary_layer", "controller", 0.0,
                  "boundary layer phi: sat(e2/phi) instead of sgn(e2); 0 = plain sgn",
                  minimum=0.0, read_only=False),
)
