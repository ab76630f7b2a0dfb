"""Control laws for the gyroscope, as compiled kernels of state, error signals, model and gains.

``control_force`` is the one implementation of every law; ``CONTROL_LAWS`` maps the
``law`` parameter of the controller node to a law and is the only list of law names
(the parameter schema takes its choices from it). To add a law, give it a code, a branch
in ``control_force`` and one entry. The force-to-rebalance loop (``ftr``) has a state of its own
and its branch in ``gyro_sim.loop.controller.control_step`` (``gyro_controller.ftr``). The model is the 9-vector θ of
``gyro_sim.core.model.ESTIMATE_NAMES`` (D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_controller.ftr import FTR
from gyro_sim.core.compiled import fma, inline_kernel, matvec2
from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import Matrix, PlantParameters, Vector, to_vector

Values = NDArray[np.float64] | tuple[float, ...]
"""A law's vector argument: an array (a node's message) or a tuple (the compiled loop's registers)."""
BACKSTEPPING = 0
"""Code of the adaptive backstepping law, eq. (15)."""
PARK = 1
"""Code of Park's model-reference adaptive law."""


@dataclass(frozen=True)
class ControlGains:
    """Gains shared by the laws (non-dimensional).

    Attributes:
        c1: Symmetric positive definite 2×2 gain of the virtual control (Park's λ).
        c2: Symmetric positive definite 2×2 gain of the second step (Park's K_v).
        rho: Robust gain ρ ≥ 0 of −ρ·sgn(e2); 0 turns the robust term off.
        boundary_layer: Width φ ≥ 0; φ > 0 replaces sgn(e2) by sat(e2/φ).
    """

    c1: Matrix
    c2: Matrix
    rho: float = 0.0
    boundary_layer: float = 0.0


@inline_kernel
def robust(e2: float, rho: float, boundary_layer: float) -> float:
    """ρ·sgn(e2), or ρ·sat(e2/φ) with a boundary layer φ > 0, for one axis."""
    if boundary_layer > 0.0:
        s = e2 / boundary_layer
        if s > 1.0:
            s = 1.0
        elif s < -1.0:
            s = -1.0
        return rho * s
    return float(rho * np.sign(e2))


@inline_kernel
def control_force(law: int, x: Values, err: Values, theta: Values, c2: NDArray[np.float64], rho: float,
                  boundary_layer: float) -> tuple[float, float]:
    """The force u = (u_x, u_y) of law ``law`` (non-dimensional).

    Backstepping, eq. (15) in the form of NOTES.md:
    u = −c2 e2 − e1 + (D̂ + 2Ω̂) q̇ + K̂ q + α̇1 − d̄̂ − ρ sgn(e2).
    Park (ref. [2], NOTES.md form): u = D̂ q̇ + K̂ q + 2Ω̂ q̇ + q̈_m − λ ė − K_v s − d̄̂; with q_m = q_d,
    λ = c1 and K_v = c2 that is backstepping without −e1 and without the robust term.

    Args:
        law: ``BACKSTEPPING`` or ``PARK``.
        x: State [q, q̇] (an array, or a tuple in the compiled loop: each is compiled apart).
        err: Error signals (e1, α1, e2, α̇1) of ``error_signals``.
        theta: The model θ the law uses (estimates, or the nominal plant for the dull law).
        c2: Gain c2 (2×2).
        rho: Robust gain ρ (backstepping only; 0 = off).
        boundary_layer: Boundary layer φ of the robust term.
    """
    w = theta[6]  # (D̂ + 2Ω̂) q̇ and K̂ q in matvec2's formula, from θ's entries
    cx, cy = fma(theta[0] + 0.0, x[2], (theta[1] + 2.0 * -w) * x[3]), fma(theta[1] + 2.0 * w, x[2],
                                                                           (theta[2] + 0.0) * x[3])
    kx, ky = fma(theta[3], x[0], theta[4] * x[1]), fma(theta[4], x[0], theta[5] * x[1])
    gx, gy = matvec2(c2, err[4], err[5])
    ux, uy = cx + kx + err[6] - gx, cy + ky + err[7] - gy
    if law == BACKSTEPPING:
        ux, uy = ux - err[0], uy - err[1]
    ux, uy = ux - theta[7], uy - theta[8]
    if law == BACKSTEPPING and rho != 0.0:
        ux, uy = ux - robust(err[4], rho, boundary_layer), uy - robust(err[5], rho, boundary_layer)
    return ux, uy


def robust_term(e2: Vector, rho: float, boundary_layer: float) -> Vector:
    """Return ρ·sgn(e2), or ρ·sat(e2/φ) with a boundary layer φ > 0."""
    if rho == 0.0:
        return np.zeros(2)
    return np.array([robust(float(e), rho, boundary_layer) for e in e2])


@dataclass(frozen=True)
class ControlLaw:
    """A control law and whether it uses the estimator's output.

    Attributes:
        name: Value of the controller's ``law`` parameter.
        adaptive: True if the loop has an estimator: the law's model comes from it, or (ftr) the rate is
            read by it; False if the law uses the nominal plant D0, K0, Ω0 and nothing estimates.
        code: The law's code in ``control_force``.
    """

    name: str
    adaptive: bool
    code: int

    def compute(self, q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters,
                gains: ControlGains) -> Vector:
        """The force u from q, q̇, the error signals and the model (``control_force`` for one gyro)."""
        errors = np.concatenate([err.e1, err.alpha1, err.e2, err.alpha1_dot])
        u = control_force(self.code, np.concatenate([q, dq]), errors, np.array(to_vector(model)),
                          np.ascontiguousarray(gains.c2, dtype=np.float64), float(gains.rho),
                          float(gains.boundary_layer))
        return np.array(u)


CONTROL_LAWS: dict[str, ControlLaw] = {
    "abc": ControlLaw("abc", True, BACKSTEPPING),
    "dull": ControlLaw("dull", False, BACKSTEPPING),
    "park": ControlLaw("park", True, PARK),
    "ftr": ControlLaw("ftr", True, FTR),
}
