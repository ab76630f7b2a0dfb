"""The controller node's parameters (group ``controller``)."""

from __future__ import annotations

from gyro_controller.laws import CONTROL_LAWS
from gyro_sim.core.parameters import ParameterSpec, symmetric_pd


def law_spec() -> ParameterSpec:
    """The ``law`` parameter, its choices the laws of ``CONTROL_LAWS`` as it is now."""
    return ParameterSpec("law", "controller", "abc", "control law", choices=tuple(CONTROL_LAWS))


CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = (
    law_spec(),
    symmetric_pd("gains.c2", "controller", "c2 of the second step (Park's K_v), row-major 2x2", read_only=False),
    ParameterSpec("robust.rho", "controller", 0.0, "robust gain rho of -rho sgn(e2); 0 = off",
                  minimum=0.0, read_only=False),
    ParameterSpec("correction.gamma", "controller", [0.0, 0.0, 0.0],
                  "[gamma_D, gamma_K, gamma_Omega] of a correction delta adapted by eq. (16) on top of the "
                  "estimates received (u uses theta^ + delta); 0 = off. With least squares the published "
                  "estimate stays the identification's and delta gives the paper's adaptive tracking",
                  length=3, minimum=0.0, read_only=False),
    ParameterSpec("robust.boundary_layer", "controller", 0.0,
                  "boundary layer phi: sat(e2/phi) instead of sgn(e2); 0 = plain sgn",
                  minimum=0.0, read_only=False),
    *(spec for law in CONTROL_LAWS.values() for spec in law.parameters),
)
"""The parameters of every law (gains, ρ, the correction), then each law's own (``ControlLaw.parameters``)."""
