"""Control laws for the gyroscope: one registry entry each, with its step kernel, state and gains.

A law is one ``ControlLaw`` in ``CONTROL_LAWS``, the only list of law names (the ``law`` parameter
takes its choices from it): its step kernel ``step(x, err, theta, state, gains, dt) → (u_x, u_y,
state)``, the size of its state, how its state starts and how its gains are read from a run's
configuration, and its own parameter specs. The compiled loop and the controller node are built
per law from the entry (``gyro_sim.loop.compiled.law_loop``), so no law pays for another's branch.

The kernel's arguments: ``x`` = [q, q̇] (a tuple in the compiled loop, an array in the node),
``err`` = (e1, α1, e2, α̇1) of ``gyro_sim.core.error_signals``, ``theta`` the model θ =
(D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y) of ``gyro_sim.core.model.ESTIMATE_NAMES``
(the estimates, or the nominal plant for a law that is not adaptive), ``state`` the law's state as a
tuple of ``state_size`` floats, ``gains`` the row of ``gains(cfg)``, ``dt`` the control period.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gyro_controller.ftr import FTR_PARAMETERS, STATE, FtrGains, FtrState, ftr_step
from gyro_sim.core.adaptation import AdaptationGains, gradient
from gyro_sim.core.compiled import Theta, fma, inline_kernel, kernel
from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import ESTIMATE_NAMES, Matrix, PlantParameters, Vector, to_vector
from gyro_sim.core.parameters import ParameterSpec, Value
from gyro_sim.core.reference import Reference

Values = NDArray[np.float64] | tuple[float, ...]
"""A law's vector argument: an array (a node's message) or a tuple (the compiled loop's registers)."""


class LawCode(IntEnum):
    """The shipped laws' codes (a law added elsewhere picks a code of its own)."""

    BACKSTEPPING = 0
    """Adaptive backstepping, eq. (15) (laws ``abc`` and ``dull``)."""
    PARK = 1
    """Park's model-reference adaptive law."""
    FTR = 2
    """The force-to-rebalance loop (``gyro_controller.ftr``)."""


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


class LawConfig(Protocol):
    """What a law and its controller read of a run's configuration (``gyro_sim.loop.config.LoopConfig`` has it)."""

    @property
    def law(self) -> ControlLaw:
        """The control law."""

    @property
    def reference(self) -> Reference:
        """The reference trajectory."""

    @property
    def dt(self) -> float:
        """Control period h."""

    @property
    def control_gains(self) -> ControlGains:
        """c1, c2, ρ, boundary layer."""

    @property
    def correction_gains(self) -> AdaptationGains | None:
        """γ of the correction δ, or None (off)."""

    @property
    def drive(self) -> FtrGains:
        """The force-to-rebalance loop's gains."""

    @property
    def nominal(self) -> PlantParameters:
        """The nominal plant D0, K0, Ω0."""

    @property
    def values(self) -> Mapping[str, Value]:
        """Every validated parameter of the run (a law's own ones included)."""


@kernel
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
def control_force(law: int, x: Values, err: Values, theta: Values, c2: Values, rho: float,
                  boundary_layer: float) -> tuple[float, float]:
    """The force u = (u_x, u_y) of backstepping or Park's law (non-dimensional).

    Backstepping, eq. (15) in the form of NOTES.md:
    u = −c2 e2 − e1 + (D̂ + 2Ω̂) q̇ + K̂ q + α̇1 − d̄̂ − ρ sgn(e2).
    Park (ref. [2], NOTES.md form): u = D̂ q̇ + K̂ q + 2Ω̂ q̇ + q̈_m − λ ė − K_v s − d̄̂; with q_m = q_d,
    λ = c1 and K_v = c2 that is backstepping without −e1 and without the robust term.

    Args:
        law: ``LawCode.BACKSTEPPING`` or ``LawCode.PARK`` (a constant where it is called: the branch folds).
        x: State [q, q̇].
        err: Error signals (e1, α1, e2, α̇1) of ``error_signals``.
        theta: The model θ the law uses (estimates, or the nominal plant for the dull law).
        c2: Gain c2, row-major (4 entries).
        rho: Robust gain ρ (backstepping only; 0 = off).
        boundary_layer: Boundary layer φ of the robust term.
    """
    w = theta[6]  # (D̂ + 2Ω̂) q̇ and K̂ q in matvec2's formula, from θ's entries
    cx, cy = fma(theta[0] + 0.0, x[2], (theta[1] + 2.0 * -w) * x[3]), fma(theta[1] + 2.0 * w, x[2],
                                                                           (theta[2] + 0.0) * x[3])
    kx, ky = fma(theta[3], x[0], theta[4] * x[1]), fma(theta[4], x[0], theta[5] * x[1])
    gx, gy = fma(c2[0], err[4], c2[1] * err[5]), fma(c2[2], err[4], c2[3] * err[5])
    ux, uy = cx + kx + err[6] - gx, cy + ky + err[7] - gy
    if law == LawCode.BACKSTEPPING:
        ux, uy = ux - err[0], uy - err[1]
    ux, uy = ux - theta[7], uy - theta[8]
    if law == LawCode.BACKSTEPPING and rho != 0.0:
        ux, uy = ux - robust(err[4], rho, boundary_layer), uy - robust(err[5], rho, boundary_layer)
    return ux, uy


def robust_term(e2: Vector, rho: float, boundary_layer: float) -> Vector:
    """Return ρ·sgn(e2), or ρ·sat(e2/φ) with a boundary layer φ > 0."""
    if rho == 0.0:
        return np.zeros(2)
    return np.array([robust(float(e), rho, boundary_layer) for e in e2])


_C2, _RHO, _LAYER, _GAMMA, _CORRECTED = 0, 4, 5, 6, 9
"""Where ``model_gains`` keeps c2 (row-major), ρ, φ, the correction's γ_D, γ_K, γ_Ω, and 1.0 if it is on."""


@inline_kernel
def _model_step(law: int, x: Values, err: Values, theta: Values, delta: Theta, gains: NDArray[np.float64],
                dt: float) -> tuple[float, float, Theta]:
    """``control_force`` on θ, or with the correction on on θ + δ_k and δ_{k+1} by eq. (16) driven by e2."""
    c2 = (gains[_C2], gains[_C2 + 1], gains[_C2 + 2], gains[_C2 + 3])
    if gains[_CORRECTED] == 0.0:
        ux, uy = control_force(law, x, err, theta, c2, gains[_RHO], gains[_LAYER])
        return ux, uy, delta
    used = (theta[0] + delta[0], theta[1] + delta[1], theta[2] + delta[2], theta[3] + delta[3], theta[4] + delta[4],
            theta[5] + delta[5], theta[6] + delta[6], theta[7], theta[8])
    ux, uy = control_force(law, x, err, used, c2, gains[_RHO], gains[_LAYER])
    gamma = (gains[_GAMMA], gains[_GAMMA + 1], gains[_GAMMA + 2])
    return ux, uy, gradient(delta, (x[0], x[1], x[2], x[3]), err[4], err[5], gamma, dt)


@inline_kernel
def backstepping_step(x: Values, err: Values, theta: Values, delta: Theta, gains: NDArray[np.float64],
                      dt: float) -> tuple[float, float, Theta]:
    """Backstepping, eq. (15), on θ (+ δ): the step kernel of laws ``abc`` and ``dull``."""
    return _model_step(LawCode.BACKSTEPPING, x, err, theta, delta, gains, dt)


@inline_kernel
def park_step(x: Values, err: Values, theta: Values, delta: Theta, gains: NDArray[np.float64],
              dt: float) -> tuple[float, float, Theta]:
    """Park's law on θ (+ δ): the step kernel of law ``park``."""
    return _model_step(LawCode.PARK, x, err, theta, delta, gains, dt)


@inline_kernel
def rebalance_step(x: Values, err: Values, theta: Values, state: FtrState, gains: NDArray[np.float64],
                   dt: float) -> tuple[float, float, FtrState]:
    """The force-to-rebalance loop (``ftr_step``): the step kernel of law ``ftr`` (it uses no model)."""
    return ftr_step((x[0], x[1], x[2], x[3]), state, gains, dt)


def model_gains(cfg: LawConfig) -> Vector:
    """The gains row of the laws on a model: c2, ρ, φ and the correction δ's γ (``_C2`` … ``_CORRECTED``)."""
    g, correction = cfg.control_gains, cfg.correction_gains
    gamma = correction.array if correction is not None else np.zeros(3)
    return np.array([*np.asarray(g.c2, dtype=np.float64).ravel(), float(g.rho), float(g.boundary_layer), *gamma,
                     1.0 if correction is not None else 0.0])


def zero_correction(cfg: LawConfig) -> Vector:
    """δ = 0: the correction to the model starts at nothing."""
    return np.zeros(len(ESTIMATE_NAMES))


@dataclass(frozen=True)
class ControlLaw:
    """A control law: everything the compiled loop, the controller node and the parameters need of it.

    Attributes:
        name: Value of the controller's ``law`` parameter.
        adaptive: True if the loop has an estimator: the law's model comes from it, or (ftr) the rate is
            read by it; False if the law uses the nominal plant D0, K0, Ω0 and nothing estimates.
        code: The law's code (``LawCode`` for the shipped laws).
        step: The step kernel (an ``inline_kernel``; see the module docstring).
        state_size: Entries of the law's state (the tuple ``step`` takes and returns).
        initial_state: The state at k = 0 from a run's configuration (``state_size`` entries).
        gains: The gains row ``step`` reads, from a run's configuration (re-read on run-time changes).
        parameters: The law's own parameter specs (group ``controller``).
        corrects: True if the law uses θ at all, so that a correction δ of it means something.
    """

    name: str
    adaptive: bool
    code: int
    step: Any
    state_size: int
    initial_state: Callable[[LawConfig], Vector]
    gains: Callable[[LawConfig], Vector]
    parameters: tuple[ParameterSpec, ...] = ()
    corrects: bool = True

    def compute(self, q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters,
                gains: ControlGains) -> Vector:
        """The force u of a law on a model from q, q̇, the error signals and the model (no correction)."""
        errors = np.concatenate([err.e1, err.alpha1, err.e2, err.alpha1_dot])
        c2 = tuple(float(c) for c in np.asarray(gains.c2, dtype=np.float64).ravel())
        u = control_force(self.code, np.concatenate([q, dq]), errors, np.array(to_vector(model)), c2,
                          float(gains.rho), float(gains.boundary_layer))
        return np.array(u)


def _ftr_state(cfg: LawConfig) -> Vector:
    return cfg.drive.initial_state()


def _ftr_gains(cfg: LawConfig) -> Vector:
    return cfg.drive.array


CONTROL_LAWS: dict[str, ControlLaw] = {
    "abc": ControlLaw("abc", True, LawCode.BACKSTEPPING, backstepping_step, len(ESTIMATE_NAMES), zero_correction,
                      model_gains),
    "dull": ControlLaw("dull", False, LawCode.BACKSTEPPING, backstepping_step, len(ESTIMATE_NAMES),
                       zero_correction, model_gains),
    "park": ControlLaw("park", True, LawCode.PARK, park_step, len(ESTIMATE_NAMES), zero_correction, model_gains),
    "ftr": ControlLaw("ftr", True, LawCode.FTR, rebalance_step, STATE, _ftr_state, _ftr_gains, FTR_PARAMETERS,
                      corrects=False),
}
"""``law`` parameter → the law."""

