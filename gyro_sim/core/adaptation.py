"""One explicit-Euler period of the paper's adaptive law, eq. (16), read as NOTES.md says.

    D̂̇ = −(γ_D/2)(q̇ σᵀ + σ q̇ᵀ),  K̂̇ = −(γ_K/2)(q σᵀ + σ qᵀ),
    Ω̂̇_z = γ_Ω (σ_x q̇_y − σ_y q̇_x),

with σ = e2 (backstepping; Park's s equals it when λ = c1). The estimator's gradient law
(``gyro_estimator.adaptive``) and the controller's correction δ (``gyro_controller.laws``) both run
it, so it sits below both. The update keeps D̂, K̂ symmetric to the last bit and Ω̂ skew.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import State, Theta, inline_kernel
from gyro_sim.core.model import Vector


@dataclass(frozen=True)
class AdaptationGains:
    """Adaptation gains γ_D, γ_K, γ_Ω > 0 (non-dimensional)."""

    gamma_d: float
    gamma_k: float
    gamma_omega: float

    @property
    def array(self) -> Vector:
        """(γ_D, γ_K, γ_Ω) as the kernels take them."""
        return np.array([self.gamma_d, self.gamma_k, self.gamma_omega], dtype=np.float64)


@inline_kernel
def gradient(theta: Theta, x: State, sigma0: float, sigma1: float,
             gamma: NDArray[np.float64] | tuple[float, float, float], dt: float) -> Theta:
    """θ_{k+1}: one explicit-Euler period of eq. (16) from θ_k, x_k = (q, q̇) and σ = e2_k.

    θ is the 9-tuple of ``ESTIMATE_NAMES``; ``gamma`` = (γ_D, γ_K, γ_Ω); d̄̂ (entries 7, 8) is not
    adapted (it stays as it is).
    """
    q0, q1, v0, v1 = x
    cd, ck = 0.5 * gamma[0] * dt, 0.5 * gamma[1] * dt
    omega_rate = sigma0 * v1 - sigma1 * v0
    return (theta[0] - cd * (v0 * sigma0 + v0 * sigma0), theta[1] - cd * (v0 * sigma1 + v1 * sigma0),
            theta[2] - cd * (v1 * sigma1 + v1 * sigma1), theta[3] - ck * (q0 * sigma0 + q0 * sigma0),
            theta[4] - ck * (q0 * sigma1 + q1 * sigma0), theta[5] - ck * (q1 * sigma1 + q1 * sigma1),
            theta[6] + gamma[2] * dt * omega_rate, theta[7], theta[8])
