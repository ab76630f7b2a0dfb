"""The controller of a run: its law, applied to the estimates plus an optional adapted correction.

With ``correction.gamma`` > 0 the controller adapts a correction δ by the paper's law,
eq. (16), driven by its own e2, and computes u with θ̂ + δ. The estimator's θ̂ is then
free to be the best estimate of the plant (least squares), while δ gives the loop the
adaptive feedback the paper's design has: under noise the gradient law's wandering
estimates act as extra loop gain (a frozen model tracks 2× worse), and under the hold
its D̂ settles where the held u is right on average. The pure loop and the controller
node both call ``control_step`` once a step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gyro_controller.ftr import FTR, FtrGains, ftr_step
from gyro_controller.laws import ControlGains, ControlLaw, Values, control_force
from gyro_estimator.adaptive import AdaptationGains, gradient
from gyro_sim.core.compiled import Theta, inline_kernel, kernel
from gyro_sim.core.error_signals import ERRORS, error_signals_at
from gyro_sim.core.model import ESTIMATE_NAMES, PlantParameters, Vector, from_vector
from gyro_sim.core.reference import Reference


@inline_kernel
def control_step(law: int, x: Values, err: Values, theta: Values, delta: Theta, c2: NDArray[np.float64],
                 rho: float, boundary_layer: float, correction_gamma: NDArray[np.float64], corrected: bool,
                 drive: NDArray[np.float64], dt: float) -> tuple[float, float, Theta]:
    """(u_x, u_y, s_{k+1}) from x_k, its error signals, the received model θ and the controller's state s_k.

    s is δ (with ``corrected``, u uses θ + δ_k), or for ``law`` = ``FTR`` the loop's state, ``drive`` its
    gains (``FtrGains.array``; the model is then not used).
    """
    if law == FTR:
        return ftr_step((x[0], x[1], x[2], x[3]), delta, drive, dt)
    if not corrected:
        ux, uy = control_force(law, x, err, theta, c2, rho, boundary_layer)
        return ux, uy, delta
    used = (theta[0] + delta[0], theta[1] + delta[1], theta[2] + delta[2], theta[3] + delta[3], theta[4] + delta[4],
            theta[5] + delta[5], theta[6] + delta[6], theta[7], theta[8])
    ux, uy = control_force(law, x, err, used, c2, rho, boundary_layer)
    return ux, uy, gradient(delta, (x[0], x[1], x[2], x[3]), err[4], err[5], correction_gamma, dt)


@kernel
def control_at(k: int, x: NDArray[np.float64], amplitude: NDArray[np.float64], frequency: NDArray[np.float64],
               phase: NDArray[np.float64], c1: NDArray[np.float64], law: int, theta: NDArray[np.float64],
               delta: NDArray[np.float64], c2: NDArray[np.float64], rho: float, boundary_layer: float,
               correction_gamma: NDArray[np.float64], corrected: bool, drive: NDArray[np.float64], dt: float,
               out: NDArray[np.float64]) -> None:
    """Write u_k into out for x_k at t_k = k·dt: the reference, the error signals and ``control_step`` in one call."""
    err = np.empty(ERRORS)
    error_signals_at(k, dt, x, amplitude, frequency, phase, c1, err)
    d = (delta[0], delta[1], delta[2], delta[3], delta[4], delta[5], delta[6], delta[7], delta[8])
    out[0], out[1], d = control_step(law, x, err, theta, d, c2, rho, boundary_layer, correction_gamma, corrected,
                                     drive, dt)
    delta[0], delta[1], delta[2], delta[3], delta[4], delta[5], delta[6], delta[7], delta[8] = d


class Controller:
    """u_k of one gyro from x_k and the received model (estimates or nominal): ``control_at`` per step.

    Args:
        law: The control law.
        reference: The reference trajectory.
        gains: c1, c2, ρ, boundary layer.
        correction: The γ of δ, or None (off).
        drive: The force-to-rebalance loop's gains (used by ``law`` ftr only).
        dt: Control period h.
    """

    def __init__(self, law: ControlLaw, reference: Reference, gains: ControlGains,
                 correction: AdaptationGains | None, drive: FtrGains, dt: float) -> None:
        self._law, self._reference, self._dt = law, reference, dt
        self._drive = drive.array
        self.retune(gains, correction)
        self.delta = drive.initial_state() if law.code == FTR else np.zeros(len(ESTIMATE_NAMES))
        """The controller's state: δ, what it adds to the received D̂, K̂, Ω̂_z (zero while off), or the
        force-to-rebalance loop's (``gyro_controller.ftr``)."""
        self._u = np.empty(2)

    def retune(self, gains: ControlGains, correction: AdaptationGains | None) -> None:
        """Take run-time changes of the gains (from the next step on)."""
        self._c1 = np.ascontiguousarray(gains.c1, dtype=np.float64)
        self._c2 = np.ascontiguousarray(gains.c2, dtype=np.float64)
        self._rho, self._layer = float(gains.rho), float(gains.boundary_layer)
        self._gamma = correction.array if correction is not None else np.zeros(3)
        self._corrected = correction is not None

    @property
    def correction(self) -> PlantParameters:
        """δ as plant parameters."""
        return from_vector(self.delta)

    def control(self, k: int, x: Vector, theta: Vector) -> Vector:
        """u_k for the state x_k = [q, q̇] and the model θ (9 entries)."""
        ref = self._reference
        control_at(k, x, ref.amplitude, ref.frequency, ref.phase, self._c1, self._law.code, theta, self.delta,
                   self._c2, self._rho, self._layer, self._gamma, self._corrected, self._drive, self._dt, self._u)
        return self._u.copy()
