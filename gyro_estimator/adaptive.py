"""Adaptive laws of eq. (16), read as NOTES.md says, and the Lyapunov function (18).

    D̂̇ = −(γ_D/2)(q̇ σᵀ + σ q̇ᵀ),  K̂̇ = −(γ_K/2)(q σᵀ + σ qᵀ),
    Ω̂̇_z = γ_Ω (σ_x q̇_y − σ_y q̇_x),

with σ = e2 (backstepping); Park's laws are the same with σ = s, which equals
e2 when λ = c1. The updates keep D̂, K̂ symmetric to the last bit and Ω̂ skew.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.adaptation import AdaptationGains, gradient
from gyro_sim.core.compiled import inline_kernel
from gyro_sim.core.model import PlantParameters, Vector, from_vector, to_vector


@inline_kernel
def gradient_step(theta: NDArray[np.float64], x: NDArray[np.float64], sigma0: float, sigma1: float,
                  gamma: NDArray[np.float64], dt: float, out: NDArray[np.float64]) -> None:
    """Write ``gradient`` of the arrays θ (9) and x = [q, q̇] into out (which may be ``theta``)."""
    t = gradient((theta[0], theta[1], theta[2], theta[3], theta[4], theta[5], theta[6], theta[7], theta[8]),
                 (x[0], x[1], x[2], x[3]), sigma0, sigma1, gamma, dt)
    out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], out[8] = t


def update_estimates(
    estimate: PlantParameters,
    q: Vector,
    dq: Vector,
    sigma: Vector,
    gains: AdaptationGains,
    dt: float,
) -> PlantParameters:
    """Advance D̂, K̂, Ω̂_z of one gyro by one control period (``gradient_step``).

    Args:
        estimate: D̂, K̂, Ω̂_z at step k.
        q: Position at step k.
        dq: Velocity at step k.
        sigma: Error signal e2 at step k.
        gains: γ_D, γ_K, γ_Ω.
        dt: Control period.

    Returns:
        The estimates at step k + 1.
    """
    theta = np.array(to_vector(estimate))
    gradient_step(theta, np.concatenate([q, dq]), float(sigma[0]), float(sigma[1]), gains.array, dt, theta)
    return from_vector(theta)


def lyapunov(
    e1: Vector, e2: Vector, estimate: PlantParameters, plant: PlantParameters, gains: AdaptationGains
) -> float:
    """Lyapunov function V of eq. (18), with X̃ = X̂ − X."""
    d_err = estimate.damping - plant.damping
    k_err = estimate.stiffness - plant.stiffness
    o_err = estimate.rate_matrix - plant.rate_matrix
    return 0.5 * float(
        e1 @ e1
        + e2 @ e2
        + np.sum(d_err * d_err) / gains.gamma_d
        + np.sum(k_err * k_err) / gains.gamma_k
        + np.sum(o_err * o_err) / gains.gamma_omega
    )
