"""The controller node's parameters (group ``controller``)."""

from __future__ import annotations

from gyro_controller.laws import CONTROL_LAWS
from gyro_sim.core.parameters import ParameterSpec, symmetric_pd

CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("law", "controller", "abc", "control law", choices=tuple(CONTROL_LAWS)),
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
    ParameterSpec("ftr.amplitude", "controller", 1e-6,
                  "law ftr: drive amplitude A held by the AGC [m] (1e-6 = q0 of the paper's device)",
                  minimum=0.0, open_minimum=True),
    *(ParameterSpec(f"ftr.{loop}_bandwidth", "controller", 2.0,
                    f"law ftr: {what} (units of omega0; 2.0 = 2,000 rad/s)", minimum=0.0, open_minimum=True)
      for loop, what in (("pll", "natural frequency of the drive PLL (damping 0.7); it starts at the nominal "
                                 "resonance sqrt(K0_xx) and locks to the true one"),
                         ("agc", "bandwidth of the amplitude loop, critically damped"),
                         ("rebalance", "bandwidth of the rebalance loop that nulls y in phase with dx/dt"),
                         ("quadrature", "bandwidth of the quadrature loop that nulls y in phase with x"))),
    ParameterSpec("ftr.sense_stiffness", "controller", 1000.0,
                  "law ftr: position feedback k_s on y (non-dimensional stiffness, as K): keeps the sense "
                  "mode above the drive for any mode split", minimum=0.0),
    ParameterSpec("ftr.sense_damping", "controller", 10.0,
                  "law ftr: velocity feedback k_d on y (non-dimensional damping, as D): damps the sense mode's "
                  "ringing", minimum=0.0),
)
