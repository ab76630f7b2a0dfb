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
squares on it is then the maximum-likelihood estimate of this regression and its
covariance σ² (Σ φᵀφ)⁻¹ is the regression's Cramér–Rao bound (``fisher_information``).

A step in d̄ (the paper's Figs 7–8) breaks "constant": an innovation whose χ² is
``jump_threshold`` times the noise variance starts a new d̄, the old one eliminated
from the sums, so d̄ re-converges in a few samples while D, K, Ω_z keep what they
learnt. ``regression`` gives the equations of one period and ``regressors`` those of a
whole run (for the bound).

The estimator is a set of arrays (``LeastSquaresState``) and one kernel that advances it
(``least_squares_step``: recursive least squares' rank-2 update of θ̂ and P, re-solved from the sums
every ``RESOLVE_PERIODS``): a single gyro holds a batch of one, the batch core holds N, and
both run the same kernel per member.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.codes import EstimatorCode
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.compiled import inline_kernel, kernel
from gyro_sim.core.model import Matrix, PlantParameters, Vector, from_vector, to_vector

PARAMETERS = 9
"""θ = (D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y)."""
ROW_COLUMNS = ((0, 1, 3, 4, 6, 7), (1, 2, 4, 5, 6, 8))
"""The entries of θ each of a period's two equations involves (``regression``: the others are 0 in Φ)."""
PAIRS = tuple((i, j) for i in range(PARAMETERS) for j in range(i, PARAMETERS)
              if any(i in row and j in row for row in ROW_COLUMNS))
"""The (i, j), i ≤ j, where Φᵀ Φ can be non-zero (36 of the upper triangle's 45)."""
OMEGA = 6
RESIDUAL_PRIOR = 1e-8
"""Weight of the prior once it is dropped: it only decides directions the data leave open
(a run that does not excite them), and biases the rest by ~1e-10 relative."""
RESOLVE_PERIODS = 1000.0
"""P and θ̂ are recomputed from the sums every this many periods (``least_squares_step``): ~1.3 µs once, against
the rank-2 update's ~0.2 µs a period; it bounds the updates' rounding to what 1,000 of them accumulate."""
MAX_JUMPS = 256
"""Jumps of d̄ whose periods are kept per member (all are counted)."""

# Entries of a member's row of LeastSquaresState.scalars.
_YY, _UNKNOWNS, _EQUATIONS, _PERIODS, _HAS_LAST, _JUMPS, _SQUARED, _OUT_W, _OUT_W2, _SHORT_W, _SHORT_YY = range(11)
SCALARS = 11
# Entries of LeastSquaresState.settings.
_PRIOR_PERIODS, _FORGETTING, _JUMP_THRESHOLD, _NOISE_FLOOR, _OUTPUT_DECAY = range(5)  # then the decays of MEMORIES
MEMORIES = (1.0, 0.5, 0.25, 2.0, 4.0)
"""The output's memories, in units of ``output_periods``: o_τ is the output, the others measure its lag."""
SHORTEST = 2
"""Index of the shortest of ``MEMORIES``: the output's σ̂ comes from its residuals."""
OUTPUT_SUMS = (PARAMETERS + 1, PARAMETERS, len(MEMORIES))
"""Shape of a member's output sums: [i, j, n] = Σw φᵀφ (i ≤ j < 9, the upper triangle) and [9, j, n] = Σw φᵀy, of
memory n of ``MEMORIES`` (the memories innermost: one period adds the same product to all five, in SIMD)."""


def _noise(*combinations: tuple[float, ...]) -> float:
    """E[Σ (c·o)²] / Var(o_τ) under white noise alone (Cov(o_a, o_b) = Var(o_τ)·2/(a + b), memories in τ)."""
    n = len(MEMORIES)
    return float(sum(c[i] * c[j] * 2.0 / (MEMORIES[i] + MEMORIES[j])
                     for c in combinations for i in range(n) for j in range(n)))


LAG = (2.0 / 3.0, 2.0, -8.0 / 3.0, 0.0, 0.0)
"""The lag of o_τ behind Ω_z, b = Σ c_i o_i: o_τ less the rate extrapolated to zero memory through o_τ, o_τ/2,
o_τ/4 (exponential filters: o_a = Ω − a·τΩ̇ + a²·τ²Ω̈ − …, so Ω ≈ (1/3)o_τ − 2 o_τ/2 + (8/3) o_τ/4). Exact for a
ramp (−r·τ); for a sine (o_a = A/(1 + iωa)) its relative error is 0.8 % at ωτ = 1/4, 3 % at 1/2 and 11 % at 1
(the −3 dB point)."""
MARGIN = (0.75, -0.75, 0.0, 0.0, 0.0)
"""The lag's own error bound, m = 0.75 (o_τ − o_τ/2): √(b² + m²) bounds |o_τ − Ω_z| at every phase of a sine
to ωτ = 1.41 (computed from the filters' responses), overstating its peak by 7–13 %; a ramp's by 7 %; the
tail of a step (e^(−t/τ), of which b is 2/3) by 0.3 %."""
LAG_NOISE = _noise(LAG, MARGIN)
"""E[b² + m²] / Var(o_τ) under noise alone: 6.50."""
QUIET_LAG = (-5.0 / 3.0, 0.0, 0.0, 2.0, -1.0 / 3.0)
"""A lag estimate of a twentieth of that noise, from o_τ, o_2τ, o_4τ: −(5/3)(o_τ − o_2τ) + (1/3)(o_2τ − o_4τ),
exact for a ramp, 11 % off at ωτ = 1/8 and 32 % at 1/4. It states the lags too small for b (a ramp's on
the paper's noise: 2.6 output σ)."""
QUIET_NOISE = _noise(QUIET_LAG)
"""E[b_q²] / Var(o_τ) under noise alone: 0.361."""
LAG_GATE = 4.0
"""A lag estimate counts above ``LAG_GATE`` times its noise's mean square (2σ of its own noise, in the filters'
model), less that: noise alone then inflates a static 1σ² by ~9 % (measured: the static RMS of error/1σ is
1.00, 1.04 with a gate of 9), where subtracting the mean alone would inflate it several-fold."""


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
        output_periods: Memory of the rate output (``least_squares_output``) in control periods.
    """

    prior_stddev: tuple[float, float, float, float] = (1.0, 1.0, 0.1, 100.0)
    prior_periods: int = 1000
    forgetting: float = 1.0
    jump_threshold: float = 100.0
    noise_floor: float = 1e-4
    output_periods: float = 10_000.0

    @property
    def array(self) -> Vector:
        """The settings as the kernels take them.

        (prior_periods, forgetting, jump_threshold, noise_floor, then the output's decay per period for
        each of ``MEMORIES``).
        """
        return np.array([self.prior_periods, self.forgetting, self.jump_threshold, self.noise_floor,
                         *(np.exp(-1.0 / (m * self.output_periods)) for m in MEMORIES)], dtype=np.float64)


@kernel
def regression(q0x: float, q0y: float, v0x: float, v0y: float, q1x: float, q1y: float, v1x: float, v1y: float,
               ux: float, uy: float, dt: float, phi: NDArray[np.float64], y: NDArray[np.float64]) -> None:
    """The period's two equations y = Φ θ + n (Φ 2×9, y 2) from x_k, x_{k+1} and u_k (module docstring).

    Row x: [−a_x, −a_y, 0, −b_x, −b_y, 0, 2a_y, 1, 0]; row y: [0, −a_x, −a_y, 0, −b_x, −b_y, −2a_x, 0, 1].
    """
    ax, ay = (q1x - q0x) / dt, (q1y - q0y) / dt
    c = dt / 12.0
    bx, by = 0.5 * (q0x + q1x) + c * (v0x - v1x), 0.5 * (q0y + q1y) + c * (v0y - v1y)
    y[0], y[1] = (v1x - v0x) / dt - ux, (v1y - v0y) / dt - uy
    phi[:] = 0.0
    phi[0, 0], phi[0, 1], phi[0, 3], phi[0, 4], phi[0, 6], phi[0, 7] = -ax, -ay, -bx, -by, 2.0 * ay, 1.0
    phi[1, 1], phi[1, 2], phi[1, 4], phi[1, 5], phi[1, 6], phi[1, 8] = -ax, -ay, -bx, -by, -2.0 * ax, 1.0


@kernel
def _regressors(state: NDArray[np.float64], control: NDArray[np.float64],
                dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n = len(state) - 1
    phi, y = np.empty((n, 2, PARAMETERS)), np.empty((n, 2))
    for k in range(n):
        a, b = state[k], state[k + 1]
        regression(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3], control[k, 0], control[k, 1], dt, phi[k], y[k])
    return phi, y


def regressors(state: Matrix, control: Matrix, dt: float) -> tuple[NDArray[np.float64], Matrix]:
    """The equations of every period of a trajectory at once.

    Args:
        state: [q, q̇] at t_0 … t_N, shape (N + 1, 4).
        control: u_0 … u_{N−1}, shape (≥ N, 2).
        dt: Control period.

    Returns:
        Φ of shape (N, 2, 9) and y of shape (N, 2).
    """
    phi, y = _regressors(np.ascontiguousarray(state, dtype=np.float64),
                         np.ascontiguousarray(control, dtype=np.float64), dt)
    return phi, y


def fisher_information(phi: NDArray[np.float64], noise_std: float) -> Matrix:
    """Σ_k Φ_kᵀ Φ_k / σ² of the regression: the Fisher information of θ for white Gaussian n."""
    flat = phi.reshape(-1, phi.shape[-1])
    info: Matrix = flat.T @ flat / noise_std**2
    return info


@inline_kernel
def factor_into(a: NDArray[np.float64], scale: NDArray[np.float64], prior_diag: NDArray[np.float64], weight: float,
                low: NDArray[np.float64]) -> bool:
    """Write into low the lower Cholesky factor L of S (A + weight·Λ) S, S = diag(scale), Λ = diag(prior_diag).

    Only the upper triangle of the symmetric ``a`` is read. False (low NaN) if the matrix is not positive
    definite.
    """
    n = PARAMETERS
    for j in range(n):
        s = scale[j] * a[j, j] * scale[j] + scale[j] * (weight * prior_diag[j]) * scale[j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > 0.0:
            low[:] = np.nan
            return False
        d = np.sqrt(s)
        low[j, j] = d
        for i in range(j + 1, n):
            s = scale[i] * a[j, i] * scale[j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s / d
            low[j, i] = 0.0
    return True


@inline_kernel
def solve_lower(low: NDArray[np.float64], b: NDArray[np.float64], out: NDArray[np.float64], first: int) -> None:
    """Write L⁻¹ b into out, for a b whose entries before ``first`` are zero (those of out are then zero too)."""
    n = PARAMETERS
    for i in range(first):
        out[i] = 0.0
    for i in range(first, n):
        s = b[i]
        for k in range(first, i):
            s -= low[i, k] * out[k]
        out[i] = s / low[i, i]


@inline_kernel
def solve_upper(low: NDArray[np.float64], v: NDArray[np.float64], out: NDArray[np.float64], last: int) -> None:
    """Write the entries from ``last`` on of L⁻ᵀ v into out[last:] (they need no earlier one)."""
    n = PARAMETERS
    for i in range(n - 1, last - 1, -1):
        s = v[i]
        for k in range(i + 1, n):
            s -= low[k, i] * out[k]
        out[i] = s / low[i, i]


@inline_kernel
def scaled_inverse(a: NDArray[np.float64], scale: NDArray[np.float64], prior_diag: NDArray[np.float64],
                   weight: float, work: NDArray[np.float64], out: NDArray[np.float64]) -> bool:
    """Write S (S (A + weight·Λ) S)⁻¹ S into out, by Cholesky in the prior's units (False, out NaN, if not SPD).

    ``work`` is (≥ 2, 9, 9) scratch space: L and L⁻¹.
    """
    n = PARAMETERS
    low, inv_low = work[0], work[1]
    if not factor_into(a, scale, prior_diag, weight, low):
        out[:] = np.nan
        return False
    for j in range(n):  # L⁻¹, lower triangular
        inv_low[j, j] = 1.0 / low[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv_low[k, j]
            inv_low[i, j] = s / low[i, i]
    for i in range(n):  # (L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹, symmetric by construction
        for j in range(i + 1):
            s = 0.0
            for k in range(i, n):
                s += inv_low[k, i] * inv_low[k, j]
            out[i, j] = out[j, i] = scale[i] * s * scale[j]
    return True


@inline_kernel
def residual_variance(info: NDArray[np.float64], rhs: NDArray[np.float64], theta: NDArray[np.float64],
                      scalars: NDArray[np.float64], settings: NDArray[np.float64]) -> float:
    """σ̂²: the residual sum of squares of θ̂ per degree of freedom (0 while the prior holds or none).

    With forgetting λ the sum, the equations and the extra unknowns of d̄'s jumps are all discounted
    by λ a period, so σ̂² estimates the noise variance per equation at any λ.
    """
    if scalars[_PERIODS] < settings[_PRIOR_PERIODS]:
        return 0.0
    dof = scalars[_EQUATIONS] - scalars[_UNKNOWNS]
    if dof <= 0.0:
        return 0.0
    fit, quad = 0.0, 0.0
    for i in range(PARAMETERS):
        fit += theta[i] * rhs[i]
        row = 0.0
        for j in range(PARAMETERS):
            row += info[i, j] * theta[j]
        quad += theta[i] * row
    ssr = scalars[_YY] - 2.0 * fit + quad
    return float(max(ssr, 0.0) / dof)


@inline_kernel
def least_squares_stddev(info: NDArray[np.float64], rhs: NDArray[np.float64], theta: NDArray[np.float64],
                         cov: NDArray[np.float64], scalars: NDArray[np.float64], settings: NDArray[np.float64],
                         out: NDArray[np.float64]) -> None:
    """Write the 1σ of each entry of θ̂ into out: sqrt(σ̂² diag P), times sqrt(Σw²/Σw) with forgetting.

    σ̂ is at least the noise floor; while the prior holds σ = 1 (the prior's own units). With
    weights w = λ^age the estimate's covariance is σ² P (Σ w² φᵀφ) P, which for stationary regressors
    is σ² P · Σw²/Σw: 1/(1 + λ) of σ² P once the memory is full, all of it at the start.
    """
    if scalars[_PERIODS] < settings[_PRIOR_PERIODS]:
        var = 1.0
    else:
        var = max(residual_variance(info, rhs, theta, scalars, settings), settings[_NOISE_FLOOR] ** 2)
        if settings[_FORGETTING] != 1.0 and scalars[_EQUATIONS] > 0.0:
            var *= scalars[_SQUARED] / scalars[_EQUATIONS]
    for i in range(PARAMETERS):
        out[i] = np.sqrt(var * max(cov[i, i], 0.0))


@kernel
def _eliminate_disturbance(info: NDArray[np.float64], rhs: NDArray[np.float64], theta0: NDArray[np.float64],
                           prior_diag: NDArray[np.float64]) -> float:
    """Eliminate the old d̄ from the sums (Schur complement); start a new one at a tiny prior.

    Returns:
        The decrease of Σ y².
    """
    a, b, c = info[7, 7], info[7, 8], info[8, 8]
    det = a * c - b * b
    i00, i01, i11 = c / det, -b / det, a / det  # M_dd⁻¹ (symmetric)
    r0, r1 = rhs[7], rhs[8]
    explained = r0 * (i00 * r0 + i01 * r1) + r1 * (i01 * r0 + i11 * r1)
    coupling = np.empty((7, 2))  # M_cd M_dd⁻¹
    for i in range(7):
        coupling[i, 0] = info[i, 7] * i00 + info[i, 8] * i01
        coupling[i, 1] = info[i, 7] * i01 + info[i, 8] * i11
    for i in range(7):
        for j in range(7):
            info[i, j] -= coupling[i, 0] * info[7, j] + coupling[i, 1] * info[8, j]
        rhs[i] -= coupling[i, 0] * r0 + coupling[i, 1] * r1
    for i in range(7):  # the two sides' rounding differs: keep M exactly symmetric
        for j in range(i):
            info[i, j] = info[j, i]
    info[7:, :] = 0.0
    info[:, 7:] = 0.0
    for i in range(7, PARAMETERS):  # keeps M invertible until the new d̄'s first equations are in
        info[i, i] = prior_diag[i]
        rhs[i] = prior_diag[i] * theta0[i]
    return float(explained)


@kernel
def least_squares_step(info: NDArray[np.float64], rhs: NDArray[np.float64], theta: NDArray[np.float64],
                       cov: NDArray[np.float64], last: NDArray[np.float64], scalars: NDArray[np.float64],
                       jumps: NDArray[np.int64], theta0: NDArray[np.float64], prior_diag: NDArray[np.float64],
                       scale: NDArray[np.float64], settings: NDArray[np.float64], x: NDArray[np.float64],
                       u0: float, u1: float, has_u: bool, dt: float, work: NDArray[np.float64],
                       out_sums: NDArray[np.float64]) -> None:
    """Take in x_k; with x_{k−1} and u_{k−1} (``has_u``) it adds the equations of period k − 1 and re-solves.

    θ̂ solves (M + Λ) θ̂ = r + Λ θ̂_0, where the prior information Λ = diag(prior 1σ)⁻² acts in full
    for ``prior_periods`` and at ``RESIDUAL_PRIOR`` after. A period's two equations Φ (2×9) move θ̂ and
    P = (M + Λ)⁻¹ by the rank-2 update of recursive least squares, K = P Φᵀ S⁻¹ with S = Φ P Φᵀ + I,
    θ̂ += K (y − Φ θ̂), P −= K Φ P (~400 multiply-adds, no division but S's); the jump test reads the same
    S. Every ``RESOLVE_PERIODS`` periods, and wherever M changes otherwise (forgetting: every period; a
    jump of d̄; the prior dropped), P is recomputed from M by Cholesky in the prior's units and θ̂ = P (r +
    Λ θ̂_0), so the rounding of the updates never accumulates over more than ``RESOLVE_PERIODS`` periods.
    ``work`` is scratch space of shape (5, 9, 9). ``out_sums`` (shape ``OUTPUT_SUMS``, or 0 rows: no rate
    output) take the same equations with the rate output's weights (``least_squares_output``; the upper
    triangles of Σw φᵀφ only: ~0.1 µs a step for five memories, a fifth of the step). They do not follow
    the jumps of d̄: the jump test also fires on a change of the rate (its innovation is Φ_Ω ΔΩ_z; 98
    jumps in the 7 ms after a noise-free step of 5 rad/s, measured), which would wipe the output's
    information; a true step of d̄ is then a transient of the output that fades with its memory.
    """
    had_last = scalars[_HAS_LAST] != 0.0
    prev = (last[0], last[1], last[2], last[3])
    for i in range(4):  # a loop: numba's slice copy checks for overlap and costs ~70 ns
        last[i] = x[i]
    scalars[_HAS_LAST] = 1.0
    if not had_last or not has_u:
        return
    phi, y, gain = work[4, :2], work[4, 2, :2], work[4, 3:5]
    regression(prev[0], prev[1], prev[2], prev[3], x[0], x[1], x[2], x[3], u0, u1, dt, phi, y)
    forgetting = settings[_FORGETTING]
    resolve = forgetting != 1.0
    if resolve:
        # The degrees of freedom are discounted with the sums: σ̂² stays the residual variance per equation.
        info *= forgetting
        rhs *= forgetting
        scalars[_YY] *= forgetting
        scalars[_EQUATIONS] *= forgetting
        scalars[_SQUARED] *= forgetting * forgetting
        scalars[_UNKNOWNS] = PARAMETERS + (scalars[_UNKNOWNS] - PARAMETERS) * forgetting
    # the innovation n = y − Φ θ̂, G = P Φᵀ and S = Φ P Φᵀ + I, of the estimate before this period
    n0, n1 = y[0], y[1]
    s00, s01, s11 = 1.0, 0.0, 1.0
    for i in range(PARAMETERS):
        n0 -= phi[0, i] * theta[i]
        n1 -= phi[1, i] * theta[i]
        p0, p1 = 0.0, 0.0
        for j in ROW_COLUMNS[0]:
            p0 += cov[i, j] * phi[0, j]
        for j in ROW_COLUMNS[1]:
            p1 += cov[i, j] * phi[1, j]
        gain[0, i], gain[1, i] = p0, p1
        s00 += phi[0, i] * p0
        s01 += phi[0, i] * p1
        s11 += phi[1, i] * p1
    det = s00 * s11 - s01 * s01
    if settings[_JUMP_THRESHOLD] > 0.0 and scalars[_PERIODS] >= settings[_PRIOR_PERIODS]:
        chi2 = (n0 * (s11 * n0 - s01 * n1) + n1 * (s00 * n1 - s01 * n0)) / det
        floor = settings[_NOISE_FLOOR] ** 2
        # σ̂² ≥ the floor: below the floor's threshold no σ̂² can call it a jump (it need not be computed)
        if chi2 > settings[_JUMP_THRESHOLD] * floor and chi2 > settings[_JUMP_THRESHOLD] * max(
                residual_variance(info, rhs, theta, scalars, settings), floor):
            scalars[_YY] -= _eliminate_disturbance(info, rhs, theta0, prior_diag)
            resolve = True
            scalars[_UNKNOWNS] += 2.0
            count = int(scalars[_JUMPS])
            if count < len(jumps):
                jumps[count] = int(scalars[_PERIODS])
            scalars[_JUMPS] += 1.0
    for r in range(2):
        for i in ROW_COLUMNS[r]:
            for j in ROW_COLUMNS[r]:
                info[i, j] += phi[r, i] * phi[r, j]
            rhs[i] += phi[r, i] * y[r]
    scalars[_YY] += y[0] * y[0] + y[1] * y[1]
    if out_sums.shape[0] > 0:
        decay = settings[_OUTPUT_DECAY]
        # the five memories' decays spelt out (a loop over them costs a third more)
        d0, d1, d2, d3, d4 = settings[_OUTPUT_DECAY:_OUTPUT_DECAY + len(MEMORIES)]
        for i, j in PAIRS:  # the upper triangle only (least_squares_output reads it); the others stay 0
            p = phi[0, i] * phi[0, j] + phi[1, i] * phi[1, j]
            out_sums[i, j, 0] = d0 * out_sums[i, j, 0] + p
            out_sums[i, j, 1] = d1 * out_sums[i, j, 1] + p
            out_sums[i, j, 2] = d2 * out_sums[i, j, 2] + p
            out_sums[i, j, 3] = d3 * out_sums[i, j, 3] + p
            out_sums[i, j, 4] = d4 * out_sums[i, j, 4] + p
        for i in range(PARAMETERS):
            p = phi[0, i] * y[0] + phi[1, i] * y[1]
            out_sums[PARAMETERS, i, 0] = d0 * out_sums[PARAMETERS, i, 0] + p
            out_sums[PARAMETERS, i, 1] = d1 * out_sums[PARAMETERS, i, 1] + p
            out_sums[PARAMETERS, i, 2] = d2 * out_sums[PARAMETERS, i, 2] + p
            out_sums[PARAMETERS, i, 3] = d3 * out_sums[PARAMETERS, i, 3] + p
            out_sums[PARAMETERS, i, 4] = d4 * out_sums[PARAMETERS, i, 4] + p
        scalars[_OUT_W] = decay * scalars[_OUT_W] + 1.0
        scalars[_OUT_W2] = decay * decay * scalars[_OUT_W2] + 1.0
        short = settings[_OUTPUT_DECAY + SHORTEST]
        scalars[_SHORT_W] = short * scalars[_SHORT_W] + 1.0
        scalars[_SHORT_YY] = short * scalars[_SHORT_YY] + (y[0] * y[0] + y[1] * y[1])
    scalars[_EQUATIONS] += 2.0
    scalars[_SQUARED] += 2.0
    scalars[_PERIODS] += 1.0
    periods = scalars[_PERIODS]
    weight = 1.0 if periods <= settings[_PRIOR_PERIODS] else RESIDUAL_PRIOR
    if resolve or periods == settings[_PRIOR_PERIODS] + 1.0 or periods % RESOLVE_PERIODS == 0.0:
        scaled_inverse(info, scale, prior_diag, weight, work, cov)
        b = gain[0]  # r + wΛθ̂_0, once
        for j in range(PARAMETERS):
            b[j] = rhs[j] + weight * prior_diag[j] * theta0[j]
        for i in range(PARAMETERS):
            t = 0.0
            for j in range(PARAMETERS):
                t += cov[i, j] * b[j]
            theta[i] = t
        return
    # K = G S⁻¹; θ̂ += K n; P −= K Gᵀ (the upper triangle, mirrored: P stays exactly symmetric)
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    for i in range(PARAMETERS):
        k0 = gain[0, i] * i00 + gain[1, i] * i01
        k1 = gain[0, i] * i01 + gain[1, i] * i11
        theta[i] += k0 * n0 + k1 * n1
        for j in range(i, PARAMETERS):
            cov[i, j] -= k0 * gain[0, j] + k1 * gain[1, j]
            cov[j, i] = cov[i, j]


@kernel
def least_squares_output(info: NDArray[np.float64], rhs: NDArray[np.float64], theta: NDArray[np.float64],
                         cov: NDArray[np.float64], scalars: NDArray[np.float64], settings: NDArray[np.float64],
                         out_sums: NDArray[np.float64], theta0: NDArray[np.float64], prior_diag: NDArray[np.float64],
                         scale: NDArray[np.float64], work: NDArray[np.float64]) -> tuple[float, float]:
    """The gyro's rate output: Ω_z of least squares over the last ``output_periods``, and its 1σ.

    ``out_sums`` (``OUTPUT_SUMS``: Σw φᵀφ, upper triangle, and Σw φᵀy for each of ``MEMORIES``) weigh
    each period by e^(−age/memory), whatever λ, so the output o_τ is a stationary sensor signal: all nine
    parameters re-estimated over the memory, a low-pass of the periods' information (−3 dB near
    1/(2π·memory)), unbiased by what the rate did before it. Its 1σ has two parts: the noise,
    σ̂ √(P_ΩΩ · Σw²/Σw) (σ̂ from the residuals over the shortest memory, Σw²/Σw the exponential
    weights' factor), and the lag of a changing rate: b² + m² (``LAG``, ``MARGIN``) where it exceeds
    ``LAG_GATE`` times its noise, else the quiet b_q² (``QUIET_LAG``) where that does, less that
    gate: 1σ² = noise² + lag². Until the prior is dropped the output is θ̂_Ω with its 1σ. Each memory's
    fit is a Cholesky factor and triangular solves (Ω_z alone needs the back substitution's last three
    entries), no inverse.
    """
    if scalars[_PERIODS] <= settings[_PRIOR_PERIODS] or scalars[_OUT_W] <= 0.0:
        sd = np.empty(PARAMETERS)
        least_squares_stddev(info, rhs, theta, cov, scalars, settings, sd)
        return theta[OMEGA], sd[OMEGA]
    rates = np.empty(len(MEMORIES))
    low, z, v, fit = work[0], work[4, 3], work[4, 4], work[4, 5]
    inverse_omega = 0.0
    var = settings[_NOISE_FLOOR] ** 2
    for n in range(len(MEMORIES)):
        sums = out_sums[:, :, n]
        factor_into(sums, scale, prior_diag, RESIDUAL_PRIOR, low)
        for j in range(PARAMETERS):
            z[j] = scale[j] * (sums[PARAMETERS, j] + RESIDUAL_PRIOR * prior_diag[j] * theta0[j])
        solve_lower(low, z, v, 0)
        solve_upper(low, v, fit, 0 if n == SHORTEST else OMEGA)  # all nine for σ̂², else Ω_z
        for i in range(0 if n == SHORTEST else OMEGA, PARAMETERS):
            fit[i] = scale[i] * fit[i]
        rates[n] = fit[OMEGA]
        if n == 0:  # P_ΩΩ = |L⁻¹ e_Ω|² scale_Ω²
            z[:] = 0.0
            z[OMEGA] = 1.0
            solve_lower(low, z, v, OMEGA)
            inverse_omega = 0.0
            for i in range(OMEGA, PARAMETERS):
                inverse_omega += v[i] * v[i]
            inverse_omega *= scale[OMEGA] ** 2
        if n == SHORTEST:
            # σ̂² from the shortest memory's own residuals: the misfit of a changing rate (that the all-data
            # fit keeps for ever after a step) leaves it 4 times faster than the output's memory.
            ssr = scalars[_SHORT_YY]
            for i in range(PARAMETERS):
                row = 0.0
                for j in range(PARAMETERS):
                    row += (sums[j, i] if j < i else sums[i, j]) * fit[j]
                ssr += fit[i] * (row - 2.0 * sums[PARAMETERS, i])
            dof = 2.0 * scalars[_SHORT_W] - PARAMETERS
            if dof > 0.0:
                var = max(ssr / dof, var)
    noise = var * scalars[_OUT_W2] / scalars[_OUT_W] * inverse_omega
    lag, margin, quiet = 0.0, 0.0, 0.0
    for n in range(len(MEMORIES)):
        lag += LAG[n] * rates[n]
        margin += MARGIN[n] * rates[n]
        quiet += QUIET_LAG[n] * rates[n]
    stated = lag * lag + margin * margin - LAG_GATE * LAG_NOISE * noise
    if stated <= 0.0:  # a lag below b's noise: the quiet estimate's
        stated = max(quiet * quiet - LAG_GATE * QUIET_NOISE * noise, 0.0)
    return rates[0], float(np.sqrt(noise + stated))


class LeastSquaresState(NamedTuple):
    """The arrays of N least-squares estimators (a single gyro is N = 1), as ``least_squares_step`` takes them.

    Build it with ``create`` or ``of``; the compiled loop takes it as one record.
    """

    scale: NDArray[np.float64]
    """The prior's 1σ per entry, shape (N, 9): M is inverted in these units."""
    prior_diag: NDArray[np.float64]
    """The prior's information, scale⁻², (N, 9)."""
    theta0: NDArray[np.float64]
    """θ̂_0, (N, 9)."""
    settings: NDArray[np.float64]
    """``LeastSquaresSettings.array`` (shared by the members)."""
    info: NDArray[np.float64]
    """M = Σ φᵀφ, (N, 9, 9)."""
    rhs: NDArray[np.float64]
    """r = Σ φᵀy, (N, 9)."""
    theta: NDArray[np.float64]
    """θ̂, shape (N, 9)."""
    covariance: NDArray[np.float64]
    """P = (M + Λ)⁻¹: the covariance of θ̂ for unit noise (times σ̂² for the real one), (N, 9, 9)."""
    last: NDArray[np.float64]
    """x_{k−1}, (N, 4)."""
    scalars: NDArray[np.float64]
    """Σ y², the counts and the output's weights, (N, ``SCALARS``)."""
    jump_periods: NDArray[np.int64]
    """The periods of the first ``MAX_JUMPS`` jumps of d̄ (−1: none), (N, ``MAX_JUMPS``)."""
    work: NDArray[np.float64]
    """Scratch space of ``least_squares_step``, (N, 5, 9, 9)."""
    out_sums: NDArray[np.float64]
    """The rate output's weighted sums (``least_squares_output``), (N, *``OUTPUT_SUMS``)."""

    @classmethod
    def create(cls, initial: NDArray[np.float64], nominal_diagonals: NDArray[np.float64],
               settings: LeastSquaresSettings) -> LeastSquaresState:
        """N estimators at rest.

        Args:
            initial: θ̂_0 of each member, shape (N, 9) (``to_vector`` rows; d̄(0) usually 0).
            nominal_diagonals: Per member, the largest |diagonal entry| of the initial D and K (the
                prior's scales), shape (N, 2).
            settings: Prior, forgetting, jump test.
        """
        members = len(initial)
        rel_d, rel_k, s_omega, s_dist = settings.prior_stddev
        scale_d, scale_k = nominal_diagonals[:, 0].copy(), nominal_diagonals[:, 1].copy()
        scale_d[scale_d == 0.0] = 1.0
        scale_k[scale_k == 0.0] = 1.0
        ones = np.ones((members, 3))
        scale = np.ascontiguousarray(np.concatenate(
            [rel_d * scale_d[:, None] * ones, rel_k * scale_k[:, None] * ones,
             np.full((members, 1), s_omega), np.full((members, 2), s_dist)], axis=1))
        theta0 = np.ascontiguousarray(initial, dtype=np.float64).copy()
        scalars = np.zeros((members, SCALARS))
        scalars[:, _UNKNOWNS] = PARAMETERS
        return cls(scale=scale, prior_diag=scale**-2.0, theta0=theta0, settings=settings.array,
                   info=np.zeros((members, PARAMETERS, PARAMETERS)), rhs=np.zeros((members, PARAMETERS)),
                   theta=theta0.copy(), covariance=scale[:, :, None] ** 2 * np.eye(PARAMETERS),
                   last=np.zeros((members, 4)), scalars=scalars,
                   jump_periods=np.full((members, MAX_JUMPS), -1, dtype=np.int64),
                   work=np.empty((members, 5, PARAMETERS, PARAMETERS)),
                   out_sums=np.zeros((members, *OUTPUT_SUMS)))

    @classmethod
    def of(cls, initial: list[PlantParameters], settings: LeastSquaresSettings) -> LeastSquaresState:
        """The state of one estimator per initial estimate."""
        theta = np.array([to_vector(p) for p in initial])
        diagonals = np.array([[np.abs(np.diagonal(p.damping)).max(), np.abs(np.diagonal(p.stiffness)).max()]
                              for p in initial])
        return cls.create(theta, diagonals, settings)

    @property
    def jumps(self) -> list[list[int]]:
        """Per member, the periods at which a jump of d̄ was detected (the first ``MAX_JUMPS``)."""
        return [[int(p) for p in row if p >= 0] for row in self.jump_periods]

    @property
    def periods(self) -> int:
        """Periods taken in so far (by member 0)."""
        return int(self.scalars[0, _PERIODS])

    def noise_variance(self, i: int = 0) -> float:
        """σ̂² of member i."""
        return float(residual_variance(self.info[i], self.rhs[i], self.theta[i], self.scalars[i], self.settings))

    def solved(self, i: int = 0) -> tuple[Vector, Matrix]:
        """θ̂ and P of member i solved anew from its sums by numpy (LU), (M + wΛ)⁻¹ (r + wΛθ̂_0).

        The reference the recursive updates are checked against (``least_squares_step``); w is the prior's
        weight at the member's period count.
        """
        weight = 1.0 if self.scalars[i, _PERIODS] <= self.settings[_PRIOR_PERIODS] else RESIDUAL_PRIOR
        info = self.info[i] + np.diag(weight * self.prior_diag[i])
        theta: Vector = np.linalg.solve(info, self.rhs[i] + weight * self.prior_diag[i] * self.theta0[i])
        covariance: Matrix = np.linalg.inv(info)
        return theta, covariance


class LeastSquaresEstimator:
    """Least squares on every period so far, in information form, with jumps of d̄, for one gyro.

    Args:
        initial: D̂(0), K̂(0), Ω̂_z(0); d̄(0) = 0 unless ``initial.disturbance`` is set.
        dt: Control period h.
        settings: Prior, forgetting, jump test.
    """

    needs_control: ClassVar[bool] = True
    code: ClassVar[int] = EstimatorCode.LEAST_SQUARES
    sampled_output: ClassVar[bool] = True  # the output's memory is its anti-alias filter

    def __init__(self, initial: PlantParameters, dt: float, settings: LeastSquaresSettings) -> None:
        self._dt = dt
        self.state = LeastSquaresState.of([initial], settings)
        self._sd = np.empty(PARAMETERS)

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> LeastSquaresEstimator:
        """Least squares at θ̂_0 = ``initial`` (the gradient law's γ are not its)."""
        return cls(initial, dt, settings)

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing to do: the γ are the gradient law's."""

    @property
    def theta(self) -> Vector:
        """θ̂ (9,)."""
        theta: Vector = self.state.theta[0]
        return theta

    @property
    def jumps(self) -> list[int]:
        """The periods at which a jump of d̄ was detected."""
        return self.state.jumps[0]

    def estimate(self) -> PlantParameters:
        """The current θ̂ as plant parameters, d̄ included."""
        return from_vector(self.theta)

    def output(self) -> tuple[float, float]:
        """The rate output and its 1σ (``least_squares_output``; non-dimensional)."""
        s = self.state
        return least_squares_output(s.info[0], s.rhs[0], s.theta[0], s.covariance[0], s.scalars[0], s.settings,
                                    s.out_sums[0], s.theta0[0], s.prior_diag[0], s.scale[0], s.work[0])

    def stddev(self) -> Vector:
        """1σ of each entry of θ̂ (``least_squares_stddev``)."""
        s = self.state
        least_squares_stddev(s.info[0], s.rhs[0], s.theta[0], s.covariance[0], s.scalars[0], s.settings, self._sd)
        return self._sd.copy()

    def update(self, q: Vector, dq: Vector, e2: Vector | None, u_prev: Vector | None) -> None:
        """Take in x_k = (q, q̇); with x_{k−1} and u_{k−1} it gives the equations of period k − 1.

        Args:
            q: q_k.
            dq: q̇_k.
            e2: Not used (the tracking error is the gradient law's signal).
            u_prev: u_{k−1} (None at k = 0).
        """
        s = self.state
        u0, u1 = (0.0, 0.0) if u_prev is None else (float(u_prev[0]), float(u_prev[1]))
        least_squares_step(s.info[0], s.rhs[0], s.theta[0], s.covariance[0], s.last[0], s.scalars[0],
                           s.jump_periods[0], s.theta0[0], s.prior_diag[0], s.scale[0], s.settings,
                           np.concatenate([q, dq]).astype(np.float64), u0, u1, u_prev is not None, self._dt,
                           s.work[0], s.out_sums[0])
