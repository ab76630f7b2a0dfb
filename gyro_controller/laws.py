"""Control laws for the gyroscope, as functions of state, reference, estimates and gains.

Every law has the signature of ``ControlLaw.compute``; ``CONTROL_LAWS`` maps the
``law`` parameter of the controller node to it and is the only list of law names
(the parameter schema takes its choices from it). To add a law, write the
function and add one entry. A law takes arrays with an optional leading batch axis
(``gyro_sim.core.model.matvec``): the nodes run it for one gyro, the Monte Carlo core
for many.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import Matrix, PlantParameters, Scalar, Vector, matvec


@dataclass(frozen=True)
class ControlGains:
    """Gains shared by the laws (non-dimensional).

    Attributes:
        c1: Symmetric positive definite 2×2 gain of the virtual control (Park's λ); (N, 2, 2) in a batch.
        c2: Symmetric positive definite 2×2 gain of the second step (Park's K_v).
        rho: Robust gain ρ ≥ 0 of −ρ·sgn(e2); 0 turns the robust term off. In a batch, shape (N, 1).
        boundary_layer: Width φ ≥ 0; φ > 0 replaces sgn(e2) by sat(e2/φ). In a batch, shape (N, 1).
    """

    c1: Matrix
    c2: Matrix
    rho: Scalar = 0.0
    boundary_layer: Scalar = 0.0


def robust_term(e2: Vector, rho: Scalar, boundary_layer: Scalar) -> Vector:
    """Return ρ·sgn(e2), or ρ·sat(e2/φ) with a boundary layer φ > 0 (per member in a batch)."""
    if np.ndim(rho) == 0 and np.ndim(boundary_layer) == 0:
        if rho == 0.0:
            return np.zeros(2)
        if boundary_layer > 0.0:
            return rho * np.clip(e2 / boundary_layer, -1.0, 1.0)
        return rho * np.sign(e2)
    layer = np.asarray(boundary_layer) > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        saturated = np.clip(e2 / boundary_layer, -1.0, 1.0)
    term: Vector = rho * np.where(layer, saturated, np.sign(e2))
    return term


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
    u = matvec(coriolis, dq) + matvec(model.stiffness, q) + err.alpha1_dot - matvec(gains.c2, err.e2) - err.e1
    if model.disturbance is not None:
        u = u - model.disturbance
    if np.ndim(gains.rho) == 0 and gains.rho == 0.0:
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
    u = matvec(coriolis, dq) + matvec(model.stiffness, q) + err.alpha1_dot - matvec(gains.c2, err.e2)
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
