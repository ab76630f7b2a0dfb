"""The estimator node's parameters (group ``estimator``)."""

from __future__ import annotations

from gyro_sim.core.parameters import ParameterSpec

ESTIMATOR_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("adaptation.gamma_d", "estimator", 100.0, "gamma_D", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_k", "estimator", 100.0, "gamma_K", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_omega", "estimator", 100.0, "gamma_Omega", minimum=0.0,
                  open_minimum=True, read_only=False),
    ParameterSpec("initial_estimate.scale", "estimator", 1.0,
                  "D^(0) = scale D0, K^(0) = scale K0 (D0, K0 nominal)", minimum=0.0),
    ParameterSpec("initial_estimate.omega_z", "estimator", 0.0, "Omega^_z(0) (units of omega0)"),
)
