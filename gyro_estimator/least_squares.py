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
learnt. ``sampled_regressions`` gives the equations of one period (of each member, in
the loop) and, through ``regressors``, of a whole run (for the bound).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.adaptive import AdaptationGains
from gyro_sim.core.model import Matrix, PlantParameters, Vector, from_vector, matvec, solve2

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


def sampled_regressions(q0: Matrix, dq0: Matrix, q1: Matrix, dq1: Matrix, u: Matrix,
                        dt: float) -> tuple[NDArray[np.float64], Matrix]:
    """The period's two equations y = Φ θ + n for each of N members (see the module docstring).

    Args:
        q0: q_k, shape (N, 2).
        dq0: q̇_k.
        q1: q_{k+1}.
        dq1: q̇_{k+1}.
        u: u_k, held over the period.
        dt: Control period h.

    Returns:
        Φ (N, 2, 9) and y (N, 2).
    """
    a = (q1 - q0) / dt
    b = 0.5 * (q0 + q1) + (dt / 12.0) * (dq0 - dq1)
    y = (dq1 - dq0) / dt - u
    return _regression_rows(a, b), y


_ROWS = np.zeros((2, PARAMETERS))
_ROWS[0, 7] = _ROWS[1, 8] = 1.0
_ENTRIES = np.array([0, 1, 3, 4, 6, 10, 11, 13, 14, 15])
"""Where in the flattened 2×9 Φ the ten data-dependent entries go (in ``_regression_rows``'s order)."""


def _regression_rows(a: Matrix, b: Matrix) -> NDArray[np.float64]:
    """Φ of shape (N, 2, 9) from the periods' mean velocities a and mean positions b, (N, 2) each.

    Row x: [−a_x, −a_y, 0, −b_x, −b_y, 0, 2a_y, 1, 0]; row y: [0, −a_x, −a_y, 0, −b_x, −b_y, −2a_x, 0, 1].
    """
    na, nb = -a, -b
    values = np.concatenate([na, nb, 2.0 * a[:, 1:], na, nb, -2.0 * a[:, :1]], axis=1)
    phi = np.repeat(_ROWS[None], len(a), axis=0)
    phi.reshape(len(a), -1)[:, _ENTRIES] = values
    return phi


def regressors(state: Matrix, control: Matrix, dt: float) -> tuple[NDArray[np.float64], Matrix]:
    """The equations of every period of a trajectory at once.

    Args:
        state: [q, q̇] at t_0 … t_N, shape (N + 1, 4).
        control: u_0 … u_{N−1}, shape (≥ N, 2).
        dt: Control period.

    Returns:
        Φ of shape (N, 2, 9) and y of shape (N, 2).
    """
    q0, dq0, q1, dq1 = state[:-1, :2], state[:-1, 2:], state[1:, :2], state[1:, 2:]
    return sampled_regressions(q0, dq0, q1, dq1, control[:len(q0)], dt)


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

    One estimator or a batch of N (``initial`` with (N, 2, 2) matrices; then q, q̇, u are
    (N, 2)): the sums always carry a leading member axis, so a single gyro is a batch of one
    and computes exactly what its member of a batch computes.

    Args:
        initial: D̂(0), K̂(0), Ω̂_z(0); d̄(0) = 0 unless ``initial.disturbance`` is set.
        dt: Control period h.
        settings: Prior, forgetting, jump test.
    """

    needs_control: ClassVar[bool] = True

    def __init__(self, initial: PlantParameters, dt: float, settings: LeastSquaresSettings) -> None:
        self._dt = dt
        self._settings = settings
        self._batch = initial.damping.ndim == 3
        damping = initial.damping if self._batch else initial.damping[None]
        stiffness = initial.stiffness if self._batch else initial.stiffness[None]
        members = len(damping)
        omega = np.broadcast_to(np.asarray(initial.omega_z, dtype=np.float64), (members,))
        dist = np.zeros((members, 2)) if initial.disturbance is None else np.broadcast_to(initial.disturbance,
                                                                                          (members, 2))
        self._theta0 = np.concatenate([damping[:, 0, :], damping[:, 1, 1:], stiffness[:, 0, :],
                                       stiffness[:, 1, 1:], omega[:, None], dist], axis=1)
        rel_d, rel_k, s_omega, s_dist = settings.prior_stddev
        scale_d = np.abs(np.diagonal(damping, axis1=1, axis2=2)).max(axis=1)
        scale_k = np.abs(np.diagonal(stiffness, axis1=1, axis2=2)).max(axis=1)
        scale_d[scale_d == 0.0] = 1.0
        scale_k[scale_k == 0.0] = 1.0
        ones = np.ones((members, 3))
        prior = np.concatenate([rel_d * scale_d[:, None] * ones, rel_k * scale_k[:, None] * ones,
                                np.full((members, 1), s_omega), np.full((members, 2), s_dist)], axis=1)
        self._prior_diag = prior**-2.0
        # Λ and Λ θ̂_0 at full weight while the prior holds, at RESIDUAL_PRIOR after it.
        weighted = {held: (1.0 if held else RESIDUAL_PRIOR) * self._prior_diag for held in (True, False)}
        self._prior_info = {held: w[:, :, None] * np.eye(PARAMETERS) for held, w in weighted.items()}
        self._prior_rhs = {held: w * self._theta0 for held, w in weighted.items()}
        self._scale = prior  # M is inverted in units of the prior's 1σ: well conditioned from the start
        self._info = np.zeros((members, PARAMETERS, PARAMETERS))
        self._rhs = np.zeros((members, PARAMETERS))
        self._yy = np.zeros(members)
        self._equations = 0
        self._unknowns = np.full(members, PARAMETERS)
        self.periods = 0
        """Periods taken in so far."""
        self.jumps: list[list[int]] = [[] for _ in range(members)]
        """Per member, the periods (k) at which a jump of d̄ was detected."""
        self.theta = self._theta0.copy()
        """θ̂, shape (members, 9)."""
        self.covariance = prior[:, :, None] ** 2 * np.eye(PARAMETERS)
        """(M + Λ)⁻¹: the covariance of θ̂ for unit noise (times σ̂² for the real one), (members, 9, 9)."""
        self._last: tuple[Vector, Vector] | None = None
        self._variance, self._variance_at = np.zeros(members), -1

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> LeastSquaresEstimator:
        """Least squares at θ̂_0 = ``initial`` (the gradient law's γ are not its)."""
        return cls(initial, dt, settings)

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing to do: the γ are the gradient law's."""

    @property
    def noise_variance(self) -> Vector:
        """σ̂² per member: residual sum of squares per degree of freedom (0 while there are none)."""
        if self._variance_at != self.periods:
            self._variance, self._variance_at = self._residual_variance(), self.periods
        return self._variance

    def _residual_variance(self) -> Vector:
        """Residual sum of squares of θ̂ over the equations' degrees of freedom."""
        dof = self._equations - self._unknowns
        if self.periods < self._settings.prior_periods:
            return np.zeros(len(dof))
        t = self.theta
        ssr = self._yy - 2.0 * _dot(t, self._rhs) + _dot(t, matvec(self._info, t))
        with np.errstate(divide="ignore", invalid="ignore"):
            var: Vector = np.where(dof > 0, np.maximum(ssr, 0.0) / dof, 0.0)
        return var

    def estimate(self) -> PlantParameters:
        """The current θ̂ as plant parameters, d̄ included (a batch: one row per member)."""
        if not self._batch:
            return from_vector(self.theta[0])
        t = self.theta
        return PlantParameters(np.stack([t[:, [0, 1]], t[:, [1, 2]]], axis=1),
                               np.stack([t[:, [3, 4]], t[:, [4, 5]]], axis=1), t[:, OMEGA].copy(), t[:, 7:].copy())

    def stddev(self) -> Vector:
        """1σ of each entry of θ̂: sqrt(σ̂² diag P), σ̂ at least ``noise_floor``.

        While the prior holds, σ = 1 is assumed (the prior's own units).
        """
        held = self.periods < self._settings.prior_periods
        var = np.ones(len(self.theta)) if held else np.maximum(self.noise_variance, self._settings.noise_floor**2)
        sd: Vector = np.sqrt(var[:, None] * np.maximum(np.diagonal(self.covariance, axis1=1, axis2=2), 0.0))
        return sd if self._batch else sd[0]

    def update(self, q: Vector, dq: Vector, e2: Vector | None, u_prev: Vector | None) -> None:
        """Take in x_k = (q, q̇); with x_{k−1} and u_{k−1} it gives the equations of period k − 1.

        Args:
            q: q_k ((N, 2) for a batch).
            dq: q̇_k.
            e2: Not used (the tracking error is the gradient law's signal).
            u_prev: u_{k−1} (None at k = 0).
        """
        if not self._batch:
            q, dq = q[None], dq[None]
            u_prev = None if u_prev is None else u_prev[None]
        last, self._last = self._last, (q, dq)
        if last is None or u_prev is None:
            return
        phi, y = sampled_regressions(last[0], last[1], q, dq, u_prev, self._dt)
        s = self._settings
        if s.forgetting != 1.0:
            self._info *= s.forgetting
            self._rhs *= s.forgetting
            self._yy *= s.forgetting
        if s.jump_threshold > 0.0 and self.periods >= s.prior_periods:
            for i in np.flatnonzero(self._jumped(phi, y)):
                self._restart_disturbance(int(i))
        phi_t = np.swapaxes(phi, 1, 2)
        self._info += phi_t @ phi
        self._rhs += matvec(phi_t, y)
        self._yy += _dot(y, y)
        self._equations += 2
        self.periods += 1
        held = self.periods <= s.prior_periods
        info = self._info + self._prior_info[held]
        rhs = self._rhs + self._prior_rhs[held]
        self.covariance, self.theta = self._solve(info, rhs)

    def _solve(self, info: NDArray[np.float64], rhs: Matrix) -> tuple[NDArray[np.float64], Matrix]:
        """(info⁻¹, info⁻¹ rhs), computed in the prior's units (θ = S z, S = diag(prior 1σ))."""
        sc = self._scale
        scaled = np.linalg.inv(sc[:, :, None] * info * sc[:, None, :])
        scaled = 0.5 * (scaled + np.swapaxes(scaled, 1, 2))
        cov = sc[:, :, None] * scaled * sc[:, None, :]
        theta: Matrix = sc * matvec(scaled, sc * rhs)
        return cov, theta

    def _jumped(self, phi: NDArray[np.float64], y: Matrix) -> NDArray[np.bool_]:
        """Is the innovation of this period too large for the noise (χ² test), per member?"""
        innovation = y - matvec(phi, self.theta)
        cov = phi @ self.covariance @ np.swapaxes(phi, 1, 2)
        cov[:, 0, 0] += 1.0
        cov[:, 1, 1] += 1.0
        chi2 = _dot(innovation, solve2(cov, innovation))
        limit = self._settings.jump_threshold * np.maximum(self.noise_variance, self._settings.noise_floor**2)
        jumped: NDArray[np.bool_] = chi2 > limit
        return jumped

    def _restart_disturbance(self, i: int) -> None:
        """Eliminate member i's old d̄ from its data (Schur complement); start a new one at zero information."""
        c, d = slice(0, 7), slice(7, PARAMETERS)
        m, r = self._info[i], self._rhs[i]
        m_dd_inv = np.linalg.inv(m[d, d])
        coupling = m[c, d] @ m_dd_inv
        info = np.zeros_like(m)
        info[c, c] = m[c, c] - coupling @ m[d, c]
        rhs = np.zeros_like(r)
        rhs[c] = r[c] - coupling @ r[d]
        self._yy[i] -= float(r[d] @ m_dd_inv @ r[d])
        # One tiny prior on the new d̄ keeps M invertible until its first equations are in.
        info[d, d] += np.diag(self._prior_diag[i, d])
        rhs[d] += self._prior_diag[i, d] * self._theta0[i, d]
        self._info[i], self._rhs[i] = info, rhs
        self._unknowns[i] += 2
        self.jumps[i].append(self.periods)


def _dot(a: Matrix, b: Matrix) -> Vector:
    """Row-wise a · b of two (N, n) arrays, by stacked matmul (each row's bits as a batch of one)."""
    out: Vector = (a[:, None, :] @ b[:, :, None])[:, 0, 0]
    return out
