"""Adaptive laws of eq. (16), read as NOTES.md says, and the Lyapunov function (18).

    D̂̇ = −(γ_D/2)(q̇ σᵀ + σ q̇ᵀ),  K̂̇ = −(γ_K/2)(q σᵀ + σ qᵀ),
    Ω̂̇_z = γ_Ω (σ_x q̇_y − σ_y q̇_x),

with σ = e2 (backstepping); Park's laws are the same with σ = s, which equals
e2 when λ = c1. The updates keep D̂, K̂ symmetric to the last bit and Ω̂ skew. Arrays
may carry a leading batch axis (one member per row), as in ``gyro_controller.laws``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_sim.core.model import PlantParameters, Scalar, Vector


@dataclass(frozen=True)
class AdaptationGains:
    """Adaptation gains γ_D, γ_K, γ_Ω > 0 (non-dimensional).

    In a batch, γ_D and γ_K have shape (N, 1, 1) and γ_Ω shape (N,).
    """

    gamma_d: Scalar
    gamma_k: Scalar
    gamma_omega: Scalar


def update_estimates(
    estimate: PlantParameters,
    q: Vector,
    dq: Vector,
    sigma: Vector,
    gains: AdaptationGains,
    dt: float,
) -> PlantParameters:
    """Advance D̂, K̂, Ω̂_z by one control period (explicit Euler of eq. (16)).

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
    d_rate = dq[..., :, None] * sigma[..., None, :]  # outer products q̇ σᵀ and q σᵀ
    k_rate = q[..., :, None] * sigma[..., None, :]
    omega_rate = sigma[..., 0] * dq[..., 1] - sigma[..., 1] * dq[..., 0]
    return PlantParameters(
        estimate.damping - (0.5 * gains.gamma_d * dt) * (d_rate + d_rate.swapaxes(-1, -2)),
        estimate.stiffness - (0.5 * gains.gamma_k * dt) * (k_rate + k_rate.swapaxes(-1, -2)),
        estimate.omega_z + gains.gamma_omega * dt * omega_rate,
    )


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
