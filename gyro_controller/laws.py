"""Control laws for the gyroscope, as functions of state, reference, estimates and gains.

Every law has the signature of ``ControlLaw.compute``; ``CONTROL_LAWS`` maps the
``law`` parameter of the controller node to it and is the only list of law names
(the parameter schema takes its choices from it). To add a law, write the
function and add one entry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import Matrix, PlantParameters, Vector, solve2
from gyro_sim.core.reference import ReferenceSample


@dataclass(frozen=True)
class ControlGains:
    """Gains shared by the laws (non-dimensional).

    Attributes:
        c1: Symmetric positive definite 2×2 gain of the virtual control (Park's λ).
        c2: Symmetric positive definite 2×2 gain of the second step (Park's K_v).
        rho: Robust gain ρ ≥ 0 of −ρ·sgn(e2); 0 turns the robust term off.
        boundary_layer: Width φ ≥ 0; φ > 0 replaces sgn(e2) by sat(e2/φ).
        hold_compensation: Solve the held u_k on the model's sampled-data step (``sampled_backstepping``).
    """

    c1: Matrix
    c2: Matrix
    rho: float = 0.0
    boundary_layer: float = 0.0
    hold_compensation: bool = False


def sampled_backstepping(q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters, gains: ControlGains,
                         ref_next: ReferenceSample, sampled: tuple[Matrix, Matrix], error_flow: Matrix) -> Vector:
    """ABC for the held control: the u_k that puts e2 at t_{k+1} where ABC's closed loop would.

    Under ABC the errors obey ė1 = e2 − c1 e1, ė2 = −e1 − c2 e2. A law evaluated at t_k and
    held over the period lags by h/2 on average (~(h/2) K q̇ of force error); instead, u_k is
    solved from the model's sampled-data step x_{k+1} = Φ x_k + Γ (u_k + d̄) so that
    e2(t_{k+1}) equals that flow ``error_flow`` = e^{A_e h} applied to (e1_k, e2_k).

    Args:
        q: Position at t_k.
        dq: Velocity at t_k.
        err: Error signals at t_k.
        model: D̂, K̂, Ω̂_z, d̄ (certainty equivalence).
        gains: c1, c2, ρ, φ.
        ref_next: The reference at t_{k+1}.
        sampled: (Φ, Γ) of the model over one period.
        error_flow: 4×4 flow of the error system over one period.

    Returns:
        u_k, with the robust term −ρ sgn(e2_k) added.
    """
    phi, gamma = sampled
    x = np.concatenate([q, dq])
    free = phi @ x if model.disturbance is None else phi @ x + gamma @ model.disturbance
    e2_next = (error_flow @ np.concatenate([err.e1, err.e2]))[2:]
    c1 = gains.c1
    reached = free[2:] - ref_next.velocity + c1 @ (free[:2] - ref_next.position)
    u = solve2(gamma[2:] + c1 @ gamma[:2], e2_next - reached)
    if gains.rho == 0.0:
        return u
    return u - robust_term(err.e2, gains.rho, gains.boundary_layer)


def error_flow(gains: ControlGains, dt: float) -> Matrix:
    """e^{A_e h} of ABC's error system A_e = [[−c1, I], [−I, −c2]] (RK4, as for the plant)."""
    a = np.block([[-gains.c1, np.eye(2)], [-np.eye(2), -gains.c2]])
    ha = dt * a
    ha2 = ha @ ha
    ha3 = ha2 @ ha
    flow: Matrix = np.eye(4) + ha + ha2 / 2.0 + ha3 / 6.0 + ha3 @ ha / 24.0
    return flow


def robust_term(e2: Vector, rho: float, boundary_layer: float) -> Vector:
    """Return ρ·sgn(e2), or ρ·sat(e2/φ) with a boundary layer φ > 0."""
    if rho == 0.0:
        return np.zeros(2)
    if boundary_layer > 0.0:
        return rho * np.clip(e2 / boundary_layer, -1.0, 1.0)
    return rho * np.sign(e2)


def backstepping_control(
    q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters, gains: ControlGains
) -> Vector:
    """Adaptive backstepping control, eq. (15) in the form of NOTES.md.

    u = −c2 e2 − e1 + (D̂ + 2Ω̂) q̇ + K̂ q + α̇1 − ρ sgn(e2), minus d̄̂ when the model has an
    estimated constant disturbance (certainty equivalence).

    Args:
        q: Position [x, y] (non-dimensional).
        dq: Velocity [ẋ, ẏ].
        err: Tracking errors of this step.
        model: D̂, K̂, Ω̂_z used by the law (estimates, or nominal for the dull law).
        gains: c2, ρ and the boundary layer (c1 is already in ``err``).

    Returns:
        Control force u = [u_x, u_y] (non-dimensional).
    """
    coriolis = model.damping + 2.0 * model.rate_matrix
    u = coriolis @ dq + model.stiffness @ q + err.alpha1_dot - gains.c2 @ err.e2 - err.e1
    if model.disturbance is not None:
        u = u - model.disturbance
    if gains.rho == 0.0:
        return u
    return u - robust_term(err.e2, gains.rho, gains.boundary_layer)


def park_control(
    q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters, gains: ControlGains
) -> Vector:
    """Park's model-reference adaptive control (ref. [2], NOTES.md form).

    u = D̂ q̇ + K̂ q + 2Ω̂ q̇ + q̈_m − λ ė − K_v s, with λ = c1, K_v = c2,
    e = q − q_m, s = ė + λ e. With q_m = q_d: q̈_m − λ ė = α̇1 and s = e2,
    so this is ``backstepping_control`` without −e1 and without the robust term
    (and, like it, minus an estimated constant disturbance).
    """
    coriolis = model.damping + 2.0 * model.rate_matrix
    u = coriolis @ dq + model.stiffness @ q + err.alpha1_dot - gains.c2 @ err.e2
    return u if model.disturbance is None else u - model.disturbance


@dataclass(frozen=True)
class ControlLaw:
    """A control law and whether it uses the estimator's output.

    Attributes:
        name: Value of the controller's ``law`` parameter.
        adaptive: True if ``model`` comes from the estimator; False if it is the
            nominal plant D0, K0, Ω0 (no adaptation).
        compute: u = compute(q, q̇, errors, model, gains).
    """

    name: str
    adaptive: bool
    compute: Callable[[Vector, Vector, TrackingErrors, PlantParameters, ControlGains], Vector]


CONTROL_LAWS: dict[str, ControlLaw] = {
    "abc": ControlLaw("abc", True, backstepping_control),
    "dull": ControlLaw("dull", False, backstepping_control),
    "park": ControlLaw("park", True, park_control),
}
