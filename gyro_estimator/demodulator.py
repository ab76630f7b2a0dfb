"""The rate of a force-to-rebalance gyro: the rebalance force demodulated against the measured drive.

The sense axis' equation, ÿ + D_yy ẏ + K_yy y = u_y − (D_xy + 2Ω_z) ẋ − K_xy x + n, with y held near
zero (``gyro_controller.ftr``), says that the force that holds y is the Coriolis force plus the
damping coupling, in phase with the drive's velocity, and the coupling spring (quadrature), in
phase with its position. The demodulator fits f = c ẋ + k x, f = u_y − (ÿ + D̂_yy ẏ + K̂_yy y) the
rebalance force less what the sense axis' small residual motion takes of it (the model's D̂_yy,
K̂_yy), by least squares with weights e^(−age/memory) (``estimator.output_time``), so the scale
factor comes from the measured drive (its amplitude and frequency are in ẋ), and reads

    Ω̂_z = (ĉ − D̂_xy)/2,   K̂_xy = k̂,

D̂_xy the model's (the nominal) damping coupling: the true one cannot be told from the rate with the
drive on one axis, and its difference is the loop's zero-rate output (d_xy − d0_xy)/(2m). The
force u_{k−1} is held over period k − 1, so it is paired with the period's mean state: the
trapezoid (x_{k−1} + x_k)/2 times tan(ωh/2)/(ωh/2), which makes it the exact mean of a sinusoid of
the drive frequency ω (from the fit's own ⟨ẋ²⟩/⟨x²⟩; without it the trapezoid's error on the
quadrature force, (ωh)²/12 of it, is 9× the thermal force noise at 300 K). Its 1σ is that of
weighted least squares, σ̂ √([M⁻¹ (Σw² r rᵀ) M⁻¹]), with σ̂² the weighted mean square of the
residual n = ĉ ẋ + k̂ x − f (the noise force per period, white).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.codes import EstimatorCode
from gyro_estimator.least_squares import LeastSquaresSettings
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.compiled import Theta, inline_kernel, tan_ratio
from gyro_sim.core.model import NO_STDDEV, OMEGA_INDEX, PlantParameters, Vector, from_vector, to_vector

QUADRATURE_INDEX = 4
"""Entry of θ that K̂_xy (the quadrature stiffness) takes."""
(_VV, _VX, _XX, _VU, _XU, _QVV, _QVX, _QXX, _NOISE, _WEIGHT, _LAST) = range(11)
SUMS = _LAST + 4
"""Entries of a demodulator's state: the weighted sums, then x_{k−1}."""
_DECAY, _D_XY, _D_YY, _K_YY, _FLOOR = range(5)


def settings_of(model: PlantParameters, settings: LeastSquaresSettings) -> NDArray[np.float64]:
    """(decay e^(−1/output_periods), D̂_xy, D̂_yy, K̂_yy, noise floor) as ``demodulator_step`` takes them."""
    return np.array([math.exp(-1.0 / settings.output_periods), float(model.damping[0, 1]),
                     float(model.damping[1, 1]), float(model.stiffness[1, 1]), settings.noise_floor])


@inline_kernel  # a plain kernel's call cost the step ~10 ns (of ~40) here, measured
def _fit(vv: float, vx: float, xx: float, vu: float, xu: float) -> tuple[float, float, float]:
    """(ĉ, k̂, det M) of the sums (det M = 0: not yet defined)."""
    det = vv * xx - vx * vx
    if not det > 1e-9 * vv * xx or vv <= 0.0:
        return 0.0, 0.0, 0.0
    return (xx * vu - vx * xu) / det, (vv * xu - vx * vu) / det, det


@inline_kernel
def demodulator_step(s: NDArray[np.float64], x: NDArray[np.float64], ux: float, uy: float, has_previous: bool,
                     h: float, settings: NDArray[np.float64], out: NDArray[np.float64], stddev: bool) -> bool:
    """Take in x_k (and u_{k−1} with x_{k−1}); write (Ω̂_z, K̂_xy, 1σ of Ω̂_z, 1σ of K̂_xy) into ``out``.

    The 1σ are written only if ``stddev`` (the compiled loop asks for them at the steps it keeps or
    publishes), ``NO_STDDEV`` and the estimates 0 while the fit is undefined.

    Returns:
        Whether the fit is defined (the drive moving): if not, θ̂ is the model's.
    """
    # The sums are read once and written once: numba cannot tell that ``s`` aliases none of the other arrays,
    # so a step that updates ``s`` in place reloads it after every store (3× the time, measured).
    vv, vx, xx, vu, xu = s[_VV], s[_VX], s[_XX], s[_VU], s[_XU]
    qvv, qvx, qxx, noise, weight = s[_QVV], s[_QVX], s[_QXX], s[_NOISE], s[_WEIGHT]
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    decay, d_xy, d_yy, k_yy, floor = settings[_DECAY], settings[_D_XY], settings[_D_YY], settings[_K_YY], \
        settings[_FLOOR]
    if has_previous:
        l0, l1, l2, l3 = s[_LAST], s[_LAST + 1], s[_LAST + 2], s[_LAST + 3]
        c, k, det = _fit(vv, vx, xx, vu, xu)
        g = 1.0
        if det > 0.0:  # the trapezoid's error on a sinusoid of the drive frequency ω² = ⟨ẋ²⟩/⟨x²⟩, undone
            g = tan_ratio(0.5 * h * math.sqrt(vv / xx))
        v = g * 0.5 * (l2 + x2)
        p = g * 0.5 * (l0 + x0)
        # the force of the coupling terms: u_y less the sense axis' own (Δẏ/h + D̂_yy ẏ + K̂_yy y)
        f = uy - ((x3 - l3) / h + g * d_yy * 0.5 * (l3 + x3) + g * k_yy * 0.5 * (l1 + x1))
        if det > 0.0:  # the noise force of this period, from the fit so far
            n = c * v + k * p - f
            noise = decay * noise + n * n
            weight = decay * weight + 1.0
        lam, lam2 = decay, decay * decay
        vv, vx, xx = lam * vv + v * v, lam * vx + v * p, lam * xx + p * p
        vu, xu = lam * vu + v * f, lam * xu + p * f
        qvv, qvx, qxx = lam2 * qvv + v * v, lam2 * qvx + v * p, lam2 * qxx + p * p
        s[_VV], s[_VX], s[_XX], s[_VU], s[_XU] = vv, vx, xx, vu, xu
        s[_QVV], s[_QVX], s[_QXX], s[_NOISE], s[_WEIGHT] = qvv, qvx, qxx, noise, weight
    s[_LAST], s[_LAST + 1], s[_LAST + 2], s[_LAST + 3] = x0, x1, x2, x3
    c, k, det = _fit(vv, vx, xx, vu, xu)
    if det == 0.0 or weight <= 0.0:
        out[0], out[1], out[2], out[3] = 0.0, 0.0, NO_STDDEV, NO_STDDEV
        return False
    out[0], out[1] = 0.5 * (c - d_xy), k
    if stddev:
        variance = max(noise / weight, floor * floor) / (det * det)
        var_c = variance * (xx * xx * qvv - 2.0 * xx * vx * qvx + vx * vx * qxx)
        var_k = variance * (vx * vx * qvv - 2.0 * vx * vv * qvx + vv * vv * qxx)
        out[2], out[3] = 0.5 * math.sqrt(max(var_c, 0.0)), math.sqrt(max(var_k, 0.0))
    return True


class DemodulatorEstimator:
    """The rate of the force-to-rebalance loop (``law: ftr``), for one gyro.

    Args:
        initial: The model: its D_xy, D_yy, K_yy enter the readout; θ̂ is it, with Ω̂_z and K̂_xy
            from the fit once it is defined (Ω̂_z = ``initial.omega_z`` before).
        dt: Control period h.
        settings: Least squares' settings: the output's memory and the noise floor.
    """

    needs_control: ClassVar[bool] = True
    code: ClassVar[int] = EstimatorCode.DEMODULATOR
    sampled_output: ClassVar[bool] = True  # the fit's memory is its anti-alias filter

    def __init__(self, initial: PlantParameters, dt: float, settings: LeastSquaresSettings) -> None:
        self._dt = dt
        self._theta0 = np.array(to_vector(initial))
        self.theta = self._theta0.copy()
        """θ̂ (9,)."""
        self._settings = settings_of(initial, settings)
        self._sums = np.zeros(SUMS)
        self._out = np.array([self._theta0[OMEGA_INDEX], self._theta0[QUADRATURE_INDEX], NO_STDDEV, NO_STDDEV])

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> DemodulatorEstimator:
        """The demodulator with ``initial`` as its model (the gradient law's γ are not its)."""
        return cls(initial, dt, settings)

    def update(self, q: Vector, dq: Vector, e2: Vector | None, u_prev: Vector | None) -> None:
        """Take in x_k = (q, q̇) and u_{k−1} (None at k = 0)."""
        u0, u1 = (0.0, 0.0) if u_prev is None else (float(u_prev[0]), float(u_prev[1]))
        defined = demodulator_step(self._sums, np.concatenate([q, dq]).astype(np.float64), u0, u1,
                                   u_prev is not None, self._dt, self._settings, self._out, True)
        self.theta = np.array(demodulated(self._theta0, self._out, defined))

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update."""
        return from_vector(self.theta)

    def stddev(self) -> Vector | None:
        """1σ of Ω̂_z and K̂_xy (``NO_STDDEV`` for the entries it does not estimate)."""
        sd = np.full(len(self.theta), NO_STDDEV)
        sd[OMEGA_INDEX], sd[QUADRATURE_INDEX] = self._out[2], self._out[3]
        return sd

    def output(self) -> tuple[float, float]:
        """Ω̂_z and its 1σ (non-dimensional)."""
        return float(self.theta[OMEGA_INDEX]), float(self._out[2])

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing to do: the γ are the gradient law's."""


@inline_kernel
def demodulated(model: NDArray[np.float64], out: NDArray[np.float64], defined: bool) -> Theta:
    """θ̂: the model with Ω̂_z and K̂_xy of ``demodulator_step``'s output (the model's while undefined)."""
    return (model[0], model[1], model[2], model[3], out[1] if defined else model[QUADRATURE_INDEX], model[5],
            out[0] if defined else model[OMEGA_INDEX], model[7], model[8])
