"""Recursive least squares on the sampled-data model: D, K, Ω_z and a constant force d̄, with a 1σ.

Over one control period the force w = u + d is held, so the plant
q̈ + (D + 2Ω) q̇ + K q = w integrates exactly to

    (q̇_{k+1} − q̇_k)/h − u_k = d̄ − (D + 2Ω) a_k − K b_k + n_k,

with a_k = (q_{k+1} − q_k)/h (the period's mean velocity) and
b_k = (q_k + q_{k+1})/2 + h (q̇_k − q̇_{k+1})/12 (its mean position, by the cubic
Hermite rule: q and q̇ are known at both ends; error O(h⁴ q⁗)). The equation is
linear in θ = (D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y) and needs no
derivative of a measured signal, so neither the hold nor differentiation biases
it; n_k is the random part of d held over the period, white with std σ. Least
squares on it is then the maximum-likelihood estimate and its covariance
σ² (Σ φᵀφ)⁻¹ is the Cramér–Rao bound (``fisher_information``).

A step in d̄ (the paper's Figs 7–8) breaks "constant": an innovation whose χ² is
``jump_threshold`` times the noise variance starts a new d̄, the old one eliminated
from the sums, so d̄ re-converges in a few samples while D, K, Ω_z keep what they
learnt. ``sampled_regression`` (one period, in the loop) and ``regressors`` (a whole
run, for the bound) are the same equations; a test holds them equal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.adaptive import AdaptationGains
from gyro_sim.core.model import Matrix, PlantParameters, Vector, from_vector, solve2, to_vector

PARAMETERS = 9
"""θ = (D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y)."""
OMEGA = 6
RESIDUAL_PRIOR = 1e-8
"""Weight of the prior once it is dropped: it only decides directions the data leave open
(a run that does not excite them), and biases the rest by ~1e-10 relative."""


@dataclass(frozen=True)
class LeastSquaresSettings:
    """Settings of the least-squares estimator (non-dimensional).

    Attributes:
        prior_stddev: 1σ of the initial estimate: [D and K entries relative to the largest
            nominal diagonal entry, Ω_z (units of ω0), d̄ (non-dimensional force)].
        prior_periods: Control periods the prior holds the estimate (the controller uses it from
            step 1); after them it is dropped and θ̂ is the plain least-squares estimate.
        forgetting: λ in (0, 1]; 1 keeps all data (constant parameters).
        jump_threshold: After the prior is dropped, an innovation whose χ² (2 degrees of freedom)
            exceeds this many noise variances marks a jump of d̄ (100: probability 2e-22 under
            noise alone); 0 = never.
        noise_floor: Smallest noise std the jump test assumes (without noise the model error of
            RK4 is ~3e-5 per equation).
    """

    prior_stddev: tuple[float, float, float, float] = (1.0, 1.0, 0.1, 100.0)
    prior_periods: int = 1000
    forgetting: float = 1.0
    jump_threshold: float = 100.0
    noise_floor: float = 1e-4


def sampled_regression(q0: Vector, dq0: Vector, q1: Vector, dq1: Vector, u: Vector,
                       dt: float) -> tuple[Matrix, Vector]:
    """The period's two equations y = Φ θ + n (see the module docstring).

    Args:
        q0: q_k.
        dq0: q̇_k.
        q1: q_{k+1}.
        dq1: q̇_{k+1}.
        u: u_k, held over the period.
        dt: Control period h.

    Returns:
        Φ (2×9) and y (2,).
    """
    a = (q1 - q0) / dt
    b = 0.5 * (q0 + q1) + (dt / 12.0) * (dq0 - dq1)
    y = (dq1 - dq0) / dt - u
    ax, ay = a
    bx, by = b
    phi = np.array([[-ax, -ay, 0.0, -bx, -by, 0.0, 2.0 * ay, 1.0, 0.0],
                    [0.0, -ax, -ay, 0.0, -bx, -by, -2.0 * ax, 0.0, 1.0]])
    return phi, y


def regressors(state: Matrix, control: Matrix, dt: float) -> tuple[NDArray[np.float64], Matrix]:
    """``sampled_regression`` for every period of a trajectory at once.

    Args:
        state: [q, q̇] at t_0 … t_N, shape (N + 1, 4).
        control: u_0 … u_{N−1}, shape (≥ N, 2).
        dt: Control period.

    Returns:
        Φ of shape (N, 2, 9) and y of shape (N, 2).
    """
    q0, dq0, q1, dq1 = state[:-1, :2], state[:-1, 2:], state[1:, :2], state[1:, 2:]
    n = len(q0)
    a = (q1 - q0) / dt
    b = 0.5 * (q0 + q1) + (dt / 12.0) * (dq0 - dq1)
    y = (dq1 - dq0) / dt - control[:n]
    phi = np.zeros((n, 2, PARAMETERS))
    phi[:, 0, 0], phi[:, 0, 1], phi[:, 0, 3], phi[:, 0, 4] = -a[:, 0], -a[:, 1], -b[:, 0], -b[:, 1]
    phi[:, 1, 1], phi[:, 1, 2], phi[:, 1, 4], phi[:, 1, 5] = -a[:, 0], -a[:, 1], -b[:, 0], -b[:, 1]
    phi[:, 0, OMEGA], phi[:, 1, OMEGA] = 2.0 * a[:, 1], -2.0 * a[:, 0]
    phi[:, 0, 7] = phi[:, 1, 8] = 1.0
    return phi, y


def fisher_information(phi: NDArray[np.float64], noise_std: float) -> Matrix:
    """Σ_k Φ_kᵀ Φ_k / σ² of the regression: the Fisher information of θ for white Gaussian n."""
    flat = phi.reshape(-1, phi.shape[-1])
    info: Matrix = flat.T @ flat / noise_std**2
    return info


class LeastSquaresEstimator:
    """Least squares on every period so far, in information form, with jumps of d̄.

    It keeps M = Σ Φᵀ Φ, r = Σ Φᵀ y and Σ yᵀy; θ̂ solves (M + Λ) θ̂ = r + Λ θ̂_0, where
    the prior information Λ = diag(prior_stddev)⁻² only acts during ``prior_periods``.
    At a jump of d̄ the old d̄ is eliminated from M, r (a Schur complement: the data keep
    what they say about D, K, Ω_z) and a new d̄ starts. σ̂² = residual sum of squares /
    (equations − unknowns); the 1σ of θ̂ is sqrt(σ̂² diag (M + Λ)⁻¹).

    Args:
        initial: D̂(0), K̂(0), Ω̂_z(0); d̄(0) = 0 unless ``initial.disturbance`` is set.
        dt: Control period h.
        settings: Prior, forgetting, jump test.
    """

    needs_control: ClassVar[bool] = True

    def __init__(self, initial: PlantParameters, dt: float, settings: LeastSquaresSettings) -> None:
        self._dt = dt
        self._settings = settings
        dist = initial.disturbance if initial.disturbance is not None else np.zeros(2)
        self._theta0 = np.array([*to_vector(initial)[:7], *dist], dtype=float)
        rel_d, rel_k, s_omega, s_dist = settings.prior_stddev
        scale_d = float(np.abs(np.diag(initial.damping)).max()) or 1.0
        scale_k = float(np.abs(np.diag(initial.stiffness)).max()) or 1.0
        prior = np.array([rel_d * scale_d] * 3 + [rel_k * scale_k] * 3 + [s_omega, s_dist, s_dist])
        self._prior = np.diag(prior**-2.0)
        self._scale = prior  # M is inverted in units of the prior's 1σ: well conditioned from the start
        self._info = np.zeros((PARAMETERS, PARAMETERS))
        self._rhs = np.zeros(PARAMETERS)
        self._yy = 0.0
        self._equations = 0
        self._unknowns = PARAMETERS
        self.periods = 0
        """Periods taken in so far."""
        self.jumps: list[int] = []
        """Periods (k) at which a jump of d̄ was detected."""
        self.theta = self._theta0.copy()
        self.covariance = np.diag(prior**2)
        """(M + Λ)⁻¹: the covariance of θ̂ for unit noise (times σ̂² for the real one)."""
        self._last: tuple[Vector, Vector] | None = None
        self._variance, self._variance_at = 0.0, -1

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> LeastSquaresEstimator:
        """Least squares at θ̂_0 = ``initial`` (the gradient law's γ are not its)."""
        return cls(initial, dt, settings)

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing to do: the γ are the gradient law's."""

    @property
    def noise_variance(self) -> float:
        """σ̂²: residual sum of squares per degree of freedom (0 while there are none)."""
        if self._variance_at != self.periods:
            self._variance, self._variance_at = self._residual_variance(), self.periods
        return self._variance

    def _residual_variance(self) -> float:
        """Residual sum of squares of θ̂ over the equations' degrees of freedom."""
        dof = self._equations - self._unknowns
        if dof <= 0 or self.periods < self._settings.prior_periods:
            return 0.0
        t = self.theta
        ssr = self._yy - 2.0 * float(t @ self._rhs) + float(t @ self._info @ t)
        return max(ssr, 0.0) / dof

    def estimate(self) -> PlantParameters:
        """The current θ̂ as plant parameters, d̄ included."""
        return from_vector(self.theta)

    def stddev(self) -> Vector:
        """1σ of each entry of θ̂: sqrt(σ̂² diag P), σ̂ at least ``noise_floor``.

        While the prior holds, σ = 1 is assumed (the prior's own units).
        """
        held = self.periods < self._settings.prior_periods
        var = 1.0 if held else max(self.noise_variance, self._settings.noise_floor**2)
        sd: Vector = np.sqrt(var * np.maximum(np.diag(self.covariance), 0.0))
        return sd

    def update(self, q: Vector, dq: Vector, e2: Vector | None, u_prev: Vector | None) -> None:
        """Take in x_k = (q, q̇); with x_{k−1} and u_{k−1} it gives the equations of period k − 1.

        Args:
            q: q_k.
            dq: q̇_k.
            e2: Not used (the tracking error is the gradient law's signal).
            u_prev: u_{k−1} (None at k = 0).
        """
        last, self._last = self._last, (q, dq)
        if last is None or u_prev is None:
            return
        phi, y = sampled_regression(last[0], last[1], q, dq, u_prev, self._dt)
        s = self._settings
        if s.forgetting != 1.0:
            self._info *= s.forgetting
            self._rhs *= s.forgetting
            self._yy *= s.forgetting
        if s.jump_threshold > 0.0 and self.periods >= s.prior_periods and self._jumped(phi, y):
            self._restart_disturbance()
        self._info += phi.T @ phi
        self._rhs += phi.T @ y
        self._yy += float(y @ y)
        self._equations += 2
        self.periods += 1
        weight = 1.0 if self.periods <= s.prior_periods else RESIDUAL_PRIOR
        info = self._info + weight * self._prior
        rhs = self._rhs + weight * (self._prior @ self._theta0)
        self.covariance, self.theta = self._solve(info, rhs)

    def _solve(self, info: Matrix, rhs: Vector) -> tuple[Matrix, Vector]:
        """(info⁻¹, info⁻¹ rhs), computed in the prior's units (θ = S z, S = diag(prior 1σ))."""
        sc = self._scale
        scaled = np.linalg.inv(sc[:, None] * info * sc[None, :])
        scaled = 0.5 * (scaled + scaled.T)
        cov = sc[:, None] * scaled * sc[None, :]
        theta: Vector = sc * (scaled @ (sc * rhs))
        return cov, theta

    def _jumped(self, phi: Matrix, y: Vector) -> bool:
        """Is the innovation of this period too large for the noise (χ² test)?"""
        innovation = y - phi @ self.theta
        cov = phi @ self.covariance @ phi.T
        cov[0, 0] += 1.0
        cov[1, 1] += 1.0
        chi2 = float(innovation @ solve2(cov, innovation))
        return chi2 > self._settings.jump_threshold * max(self.noise_variance, self._settings.noise_floor**2)

    def _restart_disturbance(self) -> None:
        """Eliminate the old d̄ from the data (Schur complement) and start a new one at zero information."""
        c, d = slice(0, 7), slice(7, PARAMETERS)
        m, r = self._info, self._rhs
        m_dd_inv = np.linalg.inv(m[d, d])
        coupling = m[c, d] @ m_dd_inv
        info = np.zeros_like(m)
        info[c, c] = m[c, c] - coupling @ m[d, c]
        rhs = np.zeros_like(r)
        rhs[c] = r[c] - coupling @ r[d]
        self._yy -= float(r[d] @ m_dd_inv @ r[d])
        self._info, self._rhs = info, rhs
        self._unknowns += 2
        self.jumps.append(self.periods)
        # One tiny prior on the new d̄ keeps M invertible until its first equations are in.
        self._info[d, d] += self._prior[d, d]
        self._rhs[d] += self._prior[d, d] @ self._theta0[d]
