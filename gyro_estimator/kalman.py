"""An extended Kalman filter on the measured position: the proof mass's state and θ together.

Behind a pick-off the loop sees y_k = q_k + n_k (white, per-sample variance R), never q̇. The filter
carries s = [q, q̇, θ] (4 + 9: θ = D̂_xx, D̂_xy, D̂_yy, K̂_xx, K̂_xy, K̂_yy, Ω̂_z, d̂_x, d̂_y) with the model
q̈ = u + d − (D + 2Ω_z J) q̇ − K q, u held over the period:

- update with y_k: S = P_qq + R I, L = P_{s,q} S⁻¹, s ← s + L (y_k − q̂), P ← P − L S Lᵀ;
- predict with u_k: the mean by RK4 of the model at θ̂ (``substeps`` per period, as the plant: RK4
  of a linear system is the plant's own Φ x + Γ w, so the prediction carries no discretisation bias);
  the covariance by F P Fᵀ + Q with F = [[Φ̃, G], [0, I]], Φ̃ = I + hA + (hA)²/2 and G = [h²/2; h]·∂q̈/∂θ
  at the period's mid-point (the gain's accuracy sets only how near the filter is to optimal, not its
  bias), Q = the thermal covariance of the nominal plant on q, q̇ and the random walks a period of θ's
  entries, ``settings[THETA_WALK + n]``: Ω_z's (the rate output's memory) and, with the temperature drift
  on, those the drift moves (K_xx, K_yy, K_xy, D_xy); the others, and every entry without drift, are
  constants.

Why not least squares on an observer's states: docs/electronics.md. The filter's θ̂ and √P_θθ are the
estimate and its 1σ; the law reads the filter's q̂, q̇̂ after the update.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.codes import EstimatorCode
from gyro_estimator.least_squares import LeastSquaresSettings
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.compiled import inline_kernel, kernel
from gyro_sim.core.model import OMEGA_INDEX, PlantParameters, Vector, from_vector
from gyro_sim.core.parameters import ParameterError

STATES = 13
"""q (2), q̇ (2), θ (9)."""
THETA0 = 4
"""Where θ starts in s."""
OMEGA = THETA0 + 6
"""Ω̂_z in s."""
VARIANCE, SIGMA, LSB, HALF_CODES, DELAY_X, DELAY_Y, CALIBRATED_DELAY = range(7)
"""The settings' entries: R (a sample's error variance), the pick-off's σ a sample, the ADC's LSB [q0] (0: no
ADC) and 2^(bits−1), its codes on each side of zero, the delays of x and of y, and the delay the filter undoes
on both (x's, calibrated, plus ``readout.delay_error``) [units of 1/ω0]."""
THETA_WALK = 7
"""Where the settings' random walks of θ's nine entries a period start (Ω_z's: the memory; the others: the drift
the filter knows; 0: constant)."""
SETTINGS = THETA_WALK + 9

Array = NDArray[np.float64]


class KalmanState(NamedTuple):
    """The filters of N members, carried from chunk to chunk."""

    mean: Array
    """s: [q̂, q̇̂] after the last update or prediction, and θ̂, (N, 13)."""
    covariance: Array
    """P, (N, 13, 13)."""
    process: Array
    """Q of q, q̇ a period (the nominal plant's thermal covariance), (N, 4, 4)."""
    settings: Array
    """``VARIANCE`` … ``CALIBRATED_DELAY`` and the walks, (N, SETTINGS)."""
    rate_variance: Array
    """The variance of Ω̂_z's error under a constant rate, (N,) (``rate_variance_step``)."""
    work: Array
    """Scratch, (N, 4, 13)."""


@inline_kernel
def _acceleration(s: Array, q0: float, q1: float, v0: float, v1: float, u0: float, u1: float) -> tuple[float, float]:
    """q̈ of the model at θ̂ = s[4:]."""
    dxx, dxy, dyy, kxx, kxy, kyy, om, fx, fy = s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12]
    ax = u0 + fx - (dxx * v0 + (dxy - 2.0 * om) * v1) - (kxx * q0 + kxy * q1)
    ay = u1 + fy - ((dxy + 2.0 * om) * v0 + dyy * v1) - (kxy * q0 + kyy * q1)
    return ax, ay


@inline_kernel
def _coupling(x_axis: bool, gx: tuple[float, float, float, float, float, float, float, float, float],
              gy: tuple[float, float, float, float, float, float, float, float, float], p: Array, j: int,
              column: bool) -> float:
    """Σ_b g_b p_{4+b}: the row x or y of ∂q̈/∂θ (``gx``, ``gy``) times P's θ entries of column (or row) j.

    Its structural zeros are skipped and its 1 not multiplied: the same sum, in the same order, to the bit.
    """
    if column:
        c4, c5, c6, c7, c8, c9, c10, c11, c12 = (p[4, j], p[5, j], p[6, j], p[7, j], p[8, j], p[9, j], p[10, j],
                                                 p[11, j], p[12, j])
    else:
        c4, c5, c6, c7, c8, c9, c10, c11, c12 = (p[j, 4], p[j, 5], p[j, 6], p[j, 7], p[j, 8], p[j, 9], p[j, 10],
                                                 p[j, 11], p[j, 12])
    total: float
    if x_axis:  # D_xx, D_xy, K_xx, K_xy, Ω_z, d_x
        total = (((((0.0 + gx[0] * c4) + gx[1] * c5) + gx[3] * c7) + gx[4] * c8) + gx[6] * c10) + c11
    else:  # D_xy, D_yy, K_xy, K_yy, Ω_z, d_y
        total = (((((0.0 + gy[1] * c5) + gy[2] * c6) + gy[4] * c8) + gy[5] * c9) + gy[6] * c10) + c12
    return total


@kernel
def rate_variance_step(variance: float, before: float, after: float) -> float:
    """The error variance of Ω̂_z under a constant rate, after an update that took P_ΩΩ from before to after.

    The filter's P_ΩΩ holds the random walk it assumes (its memory): for a constant rate it is ~2× the
    error's variance in the steady state. With the update's gain κ = 1 − after/before the error obeys
    V ← (1 − κ)² V + κ·after (the scalar filter's identity κ²/I = κ·P); without the walk V = P.
    """
    kappa = (before - after) / before if before > 0.0 else 0.0
    return (1.0 - kappa) * (1.0 - kappa) * variance + kappa * after


@inline_kernel
def kalman_update(mean: Array, cov: Array, y0: float, y1: float, variance: float, work: Array) -> None:
    """Take in y_k = (y0, y1), the measured position (module docstring); ``work`` (4, 13) is scratch."""
    s00, s01, s11 = cov[0, 0] + variance, cov[0, 1], cov[1, 1] + variance
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    n0, n1 = y0 - mean[0], y1 - mean[1]
    gain0, gain1, row0, row1 = work[0], work[1], work[2], work[3]
    for a in range(STATES):
        p0, p1 = cov[a, 0], cov[a, 1]
        gain0[a] = p0 * i00 + p1 * i01
        gain1[a] = p0 * i01 + p1 * i11
        row0[a], row1[a] = cov[0, a], cov[1, a]
        mean[a] += gain0[a] * n0 + gain1[a] * n1
    # P ← P − L P_{q,·}: the upper triangle row by row (contiguous), then mirrored (P stays symmetric to the bit)
    for a in range(STATES):
        g0, g1 = gain0[a], gain1[a]
        upper = cov[a]
        for b in range(a, STATES):
            upper[b] -= g0 * row0[b] + g1 * row1[b]
    for a in range(STATES):
        for b in range(a + 1, STATES):
            cov[b, a] = cov[a, b]


@inline_kernel
def kalman_sample(mean: Array, cov: Array, settings: Array, y0: float, y1: float, work: Array,
                  rate_variance: float) -> float:
    """Take in the pick-off's sample y_k = (y0, y1) [q0]; return ``rate_variance`` after it (``rate_variance_step``).

    The filter undoes the delay it was calibrated for (``settings[CALIBRATED_DELAY]``: x's) on both axes with its
    predicted velocity before ``kalman_update``; y's mismatch it does not know. The estimator node and the compiled
    loop call it alike.
    """
    y0 += settings[CALIBRATED_DELAY] * mean[2]
    y1 += settings[CALIBRATED_DELAY] * mean[3]
    before = cov[OMEGA, OMEGA]
    kalman_update(mean, cov, y0, y1, settings[VARIANCE], work)
    return rate_variance_step(rate_variance, before, cov[OMEGA, OMEGA])


@inline_kernel
def kalman_stddev(cov: Array, rate_variance: float, out: Array) -> None:
    """Write the 1σ of θ̂ into ``out`` (9,): √P_θθ's diagonal, Ω̂_z's from the error variance under a constant rate."""
    for n in range(9):
        out[n] = np.sqrt(cov[THETA0 + n, THETA0 + n])
    out[OMEGA_INDEX] = np.sqrt(rate_variance)


@inline_kernel
def kalman_predict(mean: Array, cov: Array, process: Array, settings: Array, u0: float, u1: float, dt: float,
                   substeps: int, work: Array, force_variance: float) -> None:
    """Move s and P over one period with u_k = (u0, u1) held (module docstring; ``settings``: its walks).

    ``force_variance``: the drive noise's relative variance a period (``Actuator.sigma``²): a force noise of
    variance force_variance·u_i² on each axis, held over the period, adds Γ diag(·) Γᵀ to Q.
    """
    q0, q1, v0, v1 = mean[0], mean[1], mean[2], mean[3]
    h = dt / substeps
    for _ in range(substeps):
        a1 = _acceleration(mean, q0, q1, v0, v1, u0, u1)
        a2 = _acceleration(mean, q0 + 0.5 * h * v0, q1 + 0.5 * h * v1, v0 + 0.5 * h * a1[0], v1 + 0.5 * h * a1[1],
                           u0, u1)
        a3 = _acceleration(mean, q0 + 0.5 * h * (v0 + 0.5 * h * a1[0]), q1 + 0.5 * h * (v1 + 0.5 * h * a1[1]),
                           v0 + 0.5 * h * a2[0], v1 + 0.5 * h * a2[1], u0, u1)
        a4 = _acceleration(mean, q0 + h * (v0 + 0.5 * h * a2[0]), q1 + h * (v1 + 0.5 * h * a2[1]),
                           v0 + h * a3[0], v1 + h * a3[1], u0, u1)
        # k1 … k4 of q are the velocities at the stages: v, v + h/2 a1, v + h/2 a2, v + h a3
        nq0 = q0 + h / 6.0 * (v0 + 2.0 * (v0 + 0.5 * h * a1[0]) + 2.0 * (v0 + 0.5 * h * a2[0]) + (v0 + h * a3[0]))
        nq1 = q1 + h / 6.0 * (v1 + 2.0 * (v1 + 0.5 * h * a1[1]) + 2.0 * (v1 + 0.5 * h * a2[1]) + (v1 + h * a3[1]))
        nv0 = v0 + h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        nv1 = v1 + h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        q0, q1, v0, v1 = nq0, nq1, nv0, nv1
    # F of the period: Φ̃ = I + hA + (hA)²/2 of A = [[0, I], [−K, −C]], C = D + 2Ω_z J; G at the mid-point
    cxx, cxy, cyx, cyy = mean[4], mean[5] - 2.0 * mean[10], mean[5] + 2.0 * mean[10], mean[6]
    kxx, kxy, kyy = mean[7], mean[8], mean[9]
    hh = dt * dt / 2.0
    c2xx, c2xy = cxx * cxx + cxy * cyx, cxx * cxy + cxy * cyy
    c2yx, c2yy = cyx * cxx + cyy * cyx, cyx * cxy + cyy * cyy
    ckxx, ckxy = cxx * kxx + cxy * kxy, cxx * kxy + cxy * kyy
    ckyx, ckyy = cyx * kxx + cyy * kxy, cyx * kxy + cyy * kyy
    phi = ((1.0 - hh * kxx, -hh * kxy, dt - hh * cxx, -hh * cxy),
           (-hh * kxy, 1.0 - hh * kyy, -hh * cyx, dt - hh * cyy),
           (-dt * kxx + hh * ckxx, -dt * kxy + hh * ckxy,
            1.0 - dt * cxx + hh * (c2xx - kxx), -dt * cxy + hh * (c2xy - kxy)),
           (-dt * kxy + hh * ckyx, -dt * kyy + hh * ckyy,
            -dt * cyx + hh * (c2yx - kxy), 1.0 - dt * cyy + hh * (c2yy - kyy)))
    mq0, mq1 = 0.5 * (mean[0] + q0), 0.5 * (mean[1] + q1)
    mv0, mv1 = 0.5 * (mean[2] + v0), 0.5 * (mean[3] + v1)
    # ∂q̈/∂θ: rows x, y; columns D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d_x, d_y
    gx = (-mv0, -mv1, 0.0, -mq0, -mq1, 0.0, 2.0 * mv1, 1.0, 0.0)
    gy = (0.0, -mv0, -mv1, 0.0, -mq0, -mq1, -2.0 * mv0, 0.0, 1.0)
    # T = [Φ̃ G] P (4 × 13): the rows of q, q̇ of F P; the rows of θ are P's own. G's rows of q and q̇ are one
    # row of ∂q̈/∂θ per axis scaled by h²/2 and h: its product with P's column j is taken once per axis.
    p0, p1, p2, p3 = phi
    for j in range(STATES):
        c0, c1, c2, c3 = cov[0, j], cov[1, j], cov[2, j], cov[3, j]
        cx, cy = _coupling(True, gx, gy, cov, j, True), _coupling(False, gx, gy, cov, j, True)
        work[0, j] = (p0[0] * c0 + p0[1] * c1 + p0[2] * c2 + p0[3] * c3) + hh * cx
        work[1, j] = (p1[0] * c0 + p1[1] * c1 + p1[2] * c2 + p1[3] * c3) + hh * cy
        work[2, j] = (p2[0] * c0 + p2[1] * c1 + p2[2] * c2 + p2[3] * c3) + dt * cx
        work[3, j] = (p3[0] * c0 + p3[1] * c1 + p3[2] * c2 + p3[3] * c3) + dt * cy
    # P' = T Fᵀ: the q, q̇ block T [Φ̃ G]ᵀ + Q, the cross block T's θ columns, the θ block unchanged
    for i in range(4):
        cx, cy = _coupling(True, gx, gy, work, i, False), _coupling(False, gx, gy, work, i, False)
        for j in range(i, 4):
            row = phi[j]
            t = row[0] * work[i, 0] + row[1] * work[i, 1] + row[2] * work[i, 2] + row[3] * work[i, 3]
            coupled = (hh if j < 2 else dt) * (cx if j % 2 == 0 else cy)
            cov[i, j] = t + coupled + process[i, j]
            cov[j, i] = cov[i, j]
        for b in range(THETA0, STATES):
            cov[i, b] = work[i, b]
            cov[b, i] = work[i, b]
    for n in range(9):
        cov[THETA0 + n, THETA0 + n] += settings[THETA_WALK + n]
    if force_variance > 0.0:
        for axis, u in ((0, u0), (1, u1)):
            w = force_variance * u * u
            cov[axis, axis] += hh * hh * w
            cov[axis, axis + 2] += hh * dt * w
            cov[axis + 2, axis] += hh * dt * w
            cov[axis + 2, axis + 2] += dt * dt * w
    mean[0], mean[1], mean[2], mean[3] = q0, q1, v0, v1


class KalmanEstimator:
    """One gyro's filter as the estimator node runs it: the compiled loop's kernels on one member's arrays.

    The pick-off's sample y_k goes in as ``update``'s q (q̇ and e2 are not read): the filter first moves over
    period k − 1 with u_{k−1} (``kalman_predict``), then takes in y_k (``kalman_sample``), as the compiled loop
    does at the end of step k − 1 and the start of step k. The law then reads ``observed`` (q̂, q̇̂) and θ̂.

    Args:
        state: The filter of one member (``gyro_sim.loop.kalman.kalman_state`` of one configuration, N = 1).
        dt: Control period h.
        substeps: RK4 steps a period (the plant's).
        force_variance: The drive noise's relative variance a period (``Actuator.sigma``²; 0: none).
    """

    needs_control: ClassVar[bool] = True
    code: ClassVar[int] = EstimatorCode.KALMAN
    sampled_output: ClassVar[bool] = True

    def __init__(self, state: KalmanState, dt: float, substeps: int, force_variance: float) -> None:
        self._mean, self._cov, self._process = state.mean[0].copy(), state.covariance[0].copy(), state.process[0].copy()
        self._settings, self._work = state.settings[0].copy(), state.work[0].copy()
        self._rate_variance = float(state.rate_variance[0])
        self._dt, self._substeps, self._force_variance = dt, substeps, force_variance
        self._stddev = np.empty(9)

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> KalmanEstimator:
        """Refused: the filter needs the pick-off and the noise model (``gyro_sim.loop.kalman.kalman_filter``)."""
        raise ParameterError("parameter 'estimator.method' = 'kalman' needs the pick-off's parameters (readout.*) "
                             "and the device's noise: gyro_sim.loop.kalman.kalman_filter builds it")

    @property
    def theta(self) -> Vector:
        """θ̂ after the last sample (9,)."""
        theta: Vector = self._mean[THETA0:]
        return theta

    @property
    def observed(self) -> Vector:
        """[q̂, q̇̂] after the last sample: what the law reads (4,)."""
        observed: Vector = self._mean[:THETA0]
        return observed

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """Move over the last period with u_{k−1} (None at k = 0: no period yet), then take in y_k = ``q``."""
        if u_prev is not None:
            kalman_predict(self._mean, self._cov, self._process, self._settings, float(u_prev[0]), float(u_prev[1]),
                           self._dt, self._substeps, self._work, self._force_variance)
        self._rate_variance = kalman_sample(self._mean, self._cov, self._settings, float(q[0]), float(q[1]),
                                            self._work, self._rate_variance)

    def estimate(self) -> PlantParameters:
        """θ̂ after the last sample."""
        return from_vector(self.theta)

    def stddev(self) -> Vector | None:
        """1σ of θ̂ (``kalman_stddev``)."""
        kalman_stddev(self._cov, self._rate_variance, self._stddev)
        return self._stddev.copy()

    def output(self) -> tuple[float, float]:
        """Ω̂_z and its 1σ (the filter's memory is its anti-alias filter: 'imu' samples it)."""
        sd = self.stddev()
        assert sd is not None
        return float(self._mean[OMEGA]), float(sd[OMEGA_INDEX])

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing: the filter has no run-time gains (its memory is ``estimator.output_time`` at the start)."""
