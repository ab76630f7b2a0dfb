"""The closed loop compiled: a chunk of steps for N members (a single run is N = 1), one loop per law.

A loop's data are typed records (NamedTuples of arrays, leading axis the member): ``Grid`` (the
chunk's steps), ``PlantArrays``, ``LawArrays``, ``EstimatorArrays`` (carried from chunk to chunk),
``ChunkInputs`` (the chunk's tabulated data), ``Recording``, ``RunningMetrics`` and ``RateMeans``.
``law_loop(law, estimator)`` gives the compiled ``advance(grid, plant, law, estimator, inputs,
recording, metrics, means)`` of one law and one estimator: ``_advance`` with the law's step kernel and
the estimator's code as constants, compiled (and cached) once per pair, so no law or estimator pays
for another's branch. ``law_controller(law)`` is the controller node's per-message kernel of the same law.

A step runs the kernels the nodes call per message, in the nodes' order: the controller reads x_k and
θ_k (the law's step), the estimator moves θ_k → θ_{k+1} from x_k (and u_{k−1}), the plant integrates
x_k → x_{k+1} under u_k + d_k held plus the thermal noise L z_k (its matrices recomputed when Ω_z(t_k)
or the temperature changes). The inputs that are data, not laws — the reference table, the draws and
the true rate of the chunk — are tabulated by the caller (``gyro_sim.loop.members``), so a member's
bits depend neither on the chunk length nor on the other members.

Every step also updates the running metrics of ``METRIC_FIELDS`` and, if asked, the rate output every
``RateMeans.every`` steps, so that a run of 10⁹ steps needs O(chunk) memory.
"""

from __future__ import annotations

import inspect
import types
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple as _to_fixed_tuple
from numpy.typing import NDArray

from gyro_controller.laws import ControlLaw
from gyro_estimator.codes import EstimatorCode
from gyro_estimator.demodulator import QUADRATURE_INDEX, demodulated, demodulator_step
from gyro_estimator.kalman import (
    DELAY_X,
    DELAY_Y,
    HALF_CODES,
    LSB,
    SIGMA,
    KalmanState,
    kalman_predict,
    kalman_sample,
    kalman_stddev,
)
from gyro_estimator.least_squares import (
    LeastSquaresState,
    least_squares_output,
    least_squares_stddev,
    least_squares_step,
)
from gyro_sim.core.adaptation import gradient
from gyro_sim.core.compiled import MATH_DIRS, kernel
from gyro_sim.core.error_signals import ERRORS, error_signals_at, errors_of
from gyro_sim.core.model import NO_STDDEV, OMEGA_INDEX
from gyro_sim.core.plant import plant_matrices, propagate, thermal_kick
from gyro_sim.core.readout import measured_position, quantised

METRIC_FIELDS = ("sum_e1_x", "sum_e1_y", "tail_sum_e1_x", "tail_sum_e1_y", "max_e1_x", "max_e1_y",
                 "outside_x", "outside_y", "peak_u_x", "peak_u_y", "omega_outside", "diverged_at", "position_clipped",
                 "force_clipped")
"""The running metrics per member: Σ e1², Σ e1² from ``tail_start`` on, max |e1|, the last step with
|e1| ≥ band (−1: none), max |u|, the last step with |Ω̂_z − Ω_z| ≥ its band, the first step k whose
|x_k| left ``max_state`` or whose θ_k (k >= 1) has an entry beyond ``max_estimate`` or not finite (−1: none),
as the plant and the estimator node stop the graph, and the periods whose position sample the ADC clipped
(either axis), and those whose force the DAC clipped. e1 is the truth's: behind a pick-off the law reads the
Kalman filter's q̂."""
_SUM, _TAIL, _MAX, _OUT, _PEAK, _OMEGA_OUT, _DIVERGED, _CLIPPED, _FORCE_CLIPPED = 0, 2, 4, 6, 8, 10, 11, 12, 13

Array = NDArray[np.float64]
to_fixed_tuple: Any = _to_fixed_tuple
"""A row as a tuple of a constant length (the law's state in registers)."""


class Grid(NamedTuple):
    """The chunk: steps k0 … k1 − 1 of ``steps``, control period ``dt``, RK4 ``substeps`` per period."""

    k0: int
    k1: int
    steps: int
    dt: float
    substeps: int


class PlantArrays(NamedTuple):
    """The true plants, carried from chunk to chunk."""

    x: Array
    """x_k = [q, q̇], (N, 4)."""
    phi: Array
    """Φ of the period at the current Ω_z and temperature, (N, 4, 4)."""
    gamma: Array
    """Γ of the period, (N, 4, 2)."""
    rate: Array
    """Ω_z of Φ, Γ, (N,)."""
    damping: Array
    """D, (N, 2, 2)."""
    stiffness: Array
    """K, (N, 2, 2)."""
    noise_factor: Array
    """L of the thermal noise w_k = L z_k, (N, 4, 4)."""
    offset: Array
    """The temperature offset ΔT [K] of Φ, Γ, (N,)."""
    drift_coefficients: Array
    """c_k, c_q, c_d of the drift, (N, 3)."""
    actuator: Array
    """The DAC's LSB (0: none), its codes each side 2^(bits−1), the drive noise's σ a period, (N, 3)."""


class LawArrays(NamedTuple):
    """The controllers: the error signals' gain, the law's gains and state, the last force."""

    c1: Array
    """c1 of the error signals, (N, 2, 2)."""
    gains: Array
    """The law's gains row (``ControlLaw.gains``), (N, G)."""
    state: Array
    """The law's state (``ControlLaw.state_size`` entries), (N, S)."""
    u_prev: Array
    """u_{k−1}, (N, 2)."""


class EstimatorArrays(NamedTuple):
    """The estimators (the arrays of the one in use; the others' may be empty)."""

    theta: Array
    """θ_k, (N, 9)."""
    stddev: Array
    """1σ of θ_k (``NO_STDDEV`` where none), (N, 9)."""
    gamma: Array
    """The gradient law's γ_D, γ_K, γ_Ω, (N, 3)."""
    least_squares: LeastSquaresState
    """Least squares' arrays (its ``out_sums`` empty: no rate output)."""
    demodulator: Array
    """The demodulator's sums, (N, SUMS)."""
    demodulator_settings: Array
    """The demodulator's settings, (N, ·); its model is ``least_squares.theta0``."""
    kalman: KalmanState
    """The Kalman filter's arrays (and the pick-off's settings)."""


class ChunkInputs(NamedTuple):
    """The chunk's data, index k − k0."""

    reference: Array
    """(q_d, q̇_d, q̈_d) at t_k, (n, 6), shared by the members."""
    rates: Array
    """Ω_z(t_k), (N, n), or (N, 0): constant (``RunningMetrics.omega_true``)."""
    disturbance: Array
    """d_k, (N, n, 2)."""
    thermal: Array
    """z_k, (N, n, 4), or (N, 0, 4): no thermal noise."""
    offsets: Array
    """ΔT_k of the drift, (N, n), or (N, 0): none."""
    readout: Array
    """The pick-off's standard normals, (N, n, 2), or (N, 0, 2): the loop reads the exact state; (N, n, 3) with a
    flicker of the delay mismatch (``gyro_sim.core.flicker``): ω0·δτ_k, y's extra delay [non-dimensional time]."""
    actuator: Array
    """The drive noise's standard normals, (N, n, 2), or (N, 0, 2): none."""


class Recording(NamedTuple):
    """A whole run's steps, step k at index k, written in place chunk by chunk (arrays of length 0: not kept)."""

    state: Array
    """x_k, (N, n, 4)."""
    control: Array
    """u_k, (N, n, 2)."""
    estimates: Array
    """θ_k, (N, n, 9)."""
    stddev: Array
    """1σ of θ_k, (N, n, 9)."""
    output: Array
    """The rate output o_k after the data through x_k and its 1σ, (N, n, 2)."""
    output_every: int
    """Least squares' output (its five fits) is computed at the steps k with (k + 1) % output_every == 0 only,
    NaN at the others (1: every step; the bag keeps one an ``imu`` interval; 0: none). The other estimators'
    is free and kept at every step."""

    @property
    def arrays(self) -> tuple[Array, Array, Array, Array, Array]:
        """The kept steps' arrays: state, control, estimates, stddev, output."""
        return self.state, self.control, self.estimates, self.stddev, self.output


class RunningMetrics(NamedTuple):
    """The metrics accumulated step by step (``METRIC_FIELDS``) and what they are measured against."""

    values: Array
    """(N, ``len(METRIC_FIELDS)``)."""
    tail_start: int
    """The first step of the tail sums."""
    band: float
    """The settling band of |e1|."""
    omega_band: Array
    """The settling band of |Ω̂_z − Ω_z|, (N,)."""
    omega_true: Array
    """Ω_z of a constant rate, (N,)."""
    max_state: float
    """|x| beyond this is divergence (``safety.max_state``)."""
    max_estimate: float
    """|θ_n| beyond this is divergence (``safety.max_estimate``)."""
    final_theta: Array
    """θ of the last step, (N, 9)."""
    final_stddev: Array
    """1σ of θ at the last step, (N, 9), of a recorded run (a recording that keeps no 1σ still has it here)."""


class RateMeans(NamedTuple):
    """The rate output every ``every`` steps (0: none), as 'imu' publishes it."""

    every: int
    sums: Array
    """The running sum of Ω̂_z over the interval (the gradient law's mean), (N,)."""
    counts: NDArray[np.int64]
    """Steps of the interval so far, (N,)."""
    means: Array
    """The chunk's samples: the rate and its 1σ, (N, samples, 2)."""
    written: NDArray[np.int64]
    """Samples written in this chunk, (N,)."""


@kernel
def _is_larger(a: float, current: float) -> bool:
    """Should ``a`` replace ``current`` as a running maximum (NaN propagates, as np.maximum's)?"""
    return a > current or a != a


@kernel
def _bounded(theta: tuple[float, ...], bound: float) -> bool:
    """Is every |θ_n| <= ``bound`` (False on NaN)? One compare a step; each entry only past it."""
    total = 0.0
    for v in theta:
        total += abs(v)
    if total <= bound:
        return True
    for v in theta:
        if not abs(v) <= bound:
            return False
    return True


# The constants of one specialisation (``law_loop``): placeholders here, never called as they are.
LAW_STEP: Any = None
LAW_STATE = 1
ESTIMATOR = EstimatorCode.NONE
# The codes as globals of their own: numba prunes a branch on a comparison of two globals before it types and
# inlines it; on ``EstimatorCode.KALMAN`` (an attribute) every loop typed and lowered every estimator's kernels.
_NONE, _GRADIENT, _LEAST_SQUARES, _DEMODULATOR, _KALMAN = (
    EstimatorCode.NONE, EstimatorCode.GRADIENT, EstimatorCode.LEAST_SQUARES, EstimatorCode.DEMODULATOR,
    EstimatorCode.KALMAN)


def _advance(grid: Grid, plant: PlantArrays, law: LawArrays, estimator: EstimatorArrays, inputs: ChunkInputs,
             recording: Recording, metrics: RunningMetrics, means: RateMeans) -> None:
    """Run steps k0 … k1 − 1 of every member i (the template of ``law_loop``: LAW_STEP, ESTIMATOR constants).

    With ``recording`` not empty the chunk's x_k, u_k, θ_k, 1σ and the rate output o_k with its 1σ are kept.
    Every ``means.every`` steps the rate output o_k after the data through x_k is written to ``means``:
    least squares' and the demodulator's output at the interval's last step, the gradient law's Ω̂_z
    averaged over the interval.
    """
    k0, k1, steps, dt, substeps = grid
    members = plant.x.shape[0]
    time_varying = inputs.rates.shape[1] > 0
    noisy = inputs.thermal.shape[1] > 0
    drifting = inputs.offsets.shape[1] > 0
    record = recording.state.shape[1] > 0
    keep_sd, keep_out = recording.stddev.shape[1] > 0, recording.output.shape[1] > 0  # (N, 0, ·): not kept
    every = means.every
    ls = estimator.least_squares
    ls_settings = ls.settings
    met_all, omega_band, omega_true = metrics.values, metrics.omega_band, metrics.omega_true
    tail_start, band, max_state, max_estimate = metrics.tail_start, metrics.band, metrics.max_state, \
        metrics.max_estimate
    for i in range(members):
        # The member's views, taken once: a view costs a reference count inside the step loop.
        xi, th, sdi, met = plant.x[i], estimator.theta[i], estimator.stddev[i], met_all[i]
        c1i, gains_i, state_i, adapt_i = law.c1[i], law.gains[i], law.state[i], estimator.gamma[i]
        phi_i, gamma_i, factor_i = plant.phi[i], plant.gamma[i], plant.noise_factor[i]
        dist_i, thermal_i = inputs.disturbance[i], inputs.thermal[i]
        info_i, rhs_i, cov_i, last_i, scalars_i, jumps_i = ls.info[i], ls.rhs[i], ls.covariance[i], ls.last[i], \
            ls.scalars[i], ls.jump_periods[i]
        theta0_i, prior_i, scale_i, work_i = ls.theta0[i], ls.prior_diag[i], ls.scale[i], ls.work[i]
        out_i = ls.out_sums[i]
        demod_i, demod_settings_i = estimator.demodulator[i], estimator.demodulator_settings[i]
        demodulated_i = np.empty(4)
        kf = estimator.kalman
        kmean_i, kcov_i, kproc_i, kset_i, kwork_i = kf.mean[i], kf.covariance[i], kf.process[i], kf.settings[i], \
            kf.work[i]
        readout_i, drive_i = inputs.readout[i], inputs.actuator[i]
        flickering = readout_i.shape[1] > 2
        dac_lsb, dac_codes, drive_sigma = plant.actuator[i, 0], plant.actuator[i, 1], plant.actuator[i, 2]
        driven = inputs.actuator.shape[1] > 0
        # x_k, θ_k and the law's state live in tuples (registers) through the chunk, in the arrays between chunks.
        xs = (xi[0], xi[1], xi[2], xi[3])
        ths = (th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7], th[8])
        des = to_fixed_tuple(state_i, LAW_STATE)
        up = (law.u_prev[i, 0], law.u_prev[i, 1])
        for k in range(k0, k1):
            j = k - k0
            due = every > 0 and means.counts[i] + 1 == every  # the rate output's interval ends at this step
            # the estimator's 1σ is read at this step: recorded, published, or left for the next chunk
            sd_read = (record and (keep_sd or keep_out)) or k == k1 - 1 or due
            ref = (inputs.reference[j, 0], inputs.reference[j, 1], inputs.reference[j, 2], inputs.reference[j, 3],
                   inputs.reference[j, 4], inputs.reference[j, 5])
            seen = xs
            if ESTIMATOR == _KALMAN:
                # the pick-off: the loop sees y_k = q_k + noise through the ADC, the law the filter's q̂, q̇̂
                ty = kset_i[DELAY_Y] + readout_i[j, 2] if flickering else kset_i[DELAY_Y]  # 1/f: y's delay wanders
                y0, y1, clipped = measured_position(xs, readout_i[j, 0], readout_i[j, 1], kset_i[SIGMA],
                                                    kset_i[DELAY_X], ty, kset_i[LSB], kset_i[HALF_CODES],
                                                    plant.damping[i], plant.stiffness[i], plant.rate[i], up)
                if clipped:
                    met[_CLIPPED] += 1.0
                kf.rate_variance[i] = kalman_sample(kmean_i, kcov_i, kset_i, y0, y1, kwork_i, kf.rate_variance[i])
                seen = (kmean_i[0], kmean_i[1], kmean_i[2], kmean_i[3])
                ths = (kmean_i[4], kmean_i[5], kmean_i[6], kmean_i[7], kmean_i[8], kmean_i[9], kmean_i[10],
                       kmean_i[11], kmean_i[12])
                if sd_read:
                    kalman_stddev(kcov_i, kf.rate_variance[i], sdi)
            err = errors_of(seen, ref, c1i)
            ux, uy, des = LAW_STEP(seen, err, ths, des, gains_i, dt)
            if dac_lsb > 0.0:  # the DAC: the loop knows the rounded force it wrote
                ux, clip_x = quantised(ux, dac_lsb, dac_codes)
                uy, clip_y = quantised(uy, dac_lsb, dac_codes)
                if clip_x or clip_y:
                    met[_FORCE_CLIPPED] += 1.0
            if ESTIMATOR == _KALMAN:
                err = errors_of(xs, ref, c1i)  # the metrics' e1: the truth's
            omega_now = inputs.rates[i, j] if time_varying else omega_true[i]
            # running metrics of step k (x_k, e1_k, u_k, θ_k)
            for a, e in ((0, err[0]), (1, err[1])):
                met[_SUM + a] += e * e
                if k >= tail_start:
                    met[_TAIL + a] += e * e
                if _is_larger(abs(e), met[_MAX + a]):
                    met[_MAX + a] = abs(e)
                if abs(e) >= band:
                    met[_OUT + a] = k
            if _is_larger(abs(ux), met[_PEAK]):
                met[_PEAK] = abs(ux)
            if _is_larger(abs(uy), met[_PEAK + 1]):
                met[_PEAK + 1] = abs(uy)
            if ESTIMATOR != _NONE and abs(ths[6] - omega_now) >= omega_band[i]:
                met[_OMEGA_OUT] = k
            norm = np.sqrt(xs[0] * xs[0] + xs[1] * xs[1] + xs[2] * xs[2] + xs[3] * xs[3])
            if met[_DIVERGED] < 0.0:
                if not norm <= max_state:
                    met[_DIVERGED] = k
                elif ESTIMATOR != _NONE and k > 0 and not _bounded(ths, max_estimate):  # θ_0: given
                    met[_DIVERGED] = k
            if record:
                for n in range(4):
                    recording.state[i, k, n] = xs[n]
                recording.control[i, k, 0], recording.control[i, k, 1] = ux, uy
                for n in range(9):
                    recording.estimates[i, k, n] = ths[n]
                if keep_sd:
                    for n in range(9):
                        recording.stddev[i, k, n] = sdi[n]
            if k == steps - 1:
                for n in range(9):
                    metrics.final_theta[i, n] = ths[n]
                    metrics.final_stddev[i, n] = sdi[n]
            if ESTIMATOR == _GRADIENT:
                ths = gradient(ths, xs, err[4], err[5], adapt_i, dt)
            elif ESTIMATOR == _LEAST_SQUARES:
                for n in range(4):
                    xi[n] = xs[n]
                least_squares_step(info_i, rhs_i, th, cov_i, last_i, scalars_i, jumps_i, theta0_i, prior_i, scale_i,
                                   ls_settings, xi, up[0], up[1], k > 0, dt, work_i, out_i)
                ths = (th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7], th[8])
                if record and (keep_sd or k == steps - 2):  # the 1σ of θ_{k+1}
                    least_squares_stddev(info_i, rhs_i, th, cov_i, scalars_i, ls_settings, sdi)
            elif ESTIMATOR == _KALMAN:
                kalman_predict(kmean_i, kcov_i, kproc_i, kset_i, ux, uy, dt, substeps, kwork_i,
                               drive_sigma * drive_sigma)
            elif ESTIMATOR == _DEMODULATOR:
                for n in range(4):
                    xi[n] = xs[n]
                with_sd = sd_read or k == steps - 2  # and the 1σ of θ_{k+1}, the final step's
                defined = demodulator_step(demod_i, xi, up[0], up[1], k > 0, dt, demod_settings_i, demodulated_i,
                                           with_sd)
                ths = demodulated(theta0_i, demodulated_i, defined)  # the model: the initial estimate
                if with_sd:
                    sdi[QUADRATURE_INDEX], sdi[OMEGA_INDEX] = demodulated_i[3], demodulated_i[2]
            if ESTIMATOR != _NONE and (record or every > 0):
                # the rate output after the data through x_k, as the estimator node publishes it: least
                # squares' output sampled at the interval's end (its memory is the anti-alias filter), the
                # gradient law's Ω̂_z averaged over the interval (it carries the drive's ripple)
                if every > 0:
                    means.counts[i] += 1
                o_rate, o_sd = ths[6], NO_STDDEV
                if ESTIMATOR == _LEAST_SQUARES:
                    if due or (keep_out and recording.output_every > 0 and (k + 1) % recording.output_every == 0):
                        o_rate, o_sd = least_squares_output(info_i, rhs_i, th, cov_i, scalars_i, ls_settings, out_i,
                                                            theta0_i, prior_i, scale_i, work_i)
                    else:
                        o_rate, o_sd = np.nan, np.nan
                    sample = o_rate
                elif ESTIMATOR == _DEMODULATOR or ESTIMATOR == _KALMAN:
                    o_sd = sdi[OMEGA_INDEX]
                    sample = o_rate
                else:
                    if every > 0:
                        means.sums[i] += o_rate
                    sample = means.sums[i] / every if due else 0.0
                if keep_out:
                    recording.output[i, k, 0], recording.output[i, k, 1] = o_rate, o_sd
                if due:
                    means.means[i, means.written[i], 0] = sample
                    means.means[i, means.written[i], 1] = o_sd
                    means.written[i] += 1
                    means.sums[i], means.counts[i] = 0.0, 0
            up = (ux, uy)
            changed = False
            if time_varying and inputs.rates[i, j] != plant.rate[i]:
                plant.rate[i], changed = inputs.rates[i, j], True
            if drifting and inputs.offsets[i, j] != plant.offset[i]:
                plant.offset[i], changed = inputs.offsets[i, j], True
            if changed:
                phi_new, gamma_new = plant_matrices(plant.damping[i], plant.stiffness[i], plant.drift_coefficients[i],
                                                    plant.offset[i], drifting, plant.rate[i], dt, substeps)
                # element by element: an array's slice assignment compiles numba's shape-mismatch error (~2 s)
                for a in range(4):
                    for b in range(4):
                        phi_i[a, b] = phi_new[a, b]
                    gamma_i[a, 0], gamma_i[a, 1] = gamma_new[a, 0], gamma_new[a, 1]
            fx, fy = ux, uy
            if driven:  # the drive voltage's noise, which the loop does not know
                fx, fy = ux * (1.0 + drive_sigma * drive_i[j, 0]), uy * (1.0 + drive_sigma * drive_i[j, 1])
            xs = propagate(phi_i, gamma_i, xs, fx + dist_i[j, 0], fy + dist_i[j, 1])
            if noisy:
                xs = thermal_kick(xs, factor_i, thermal_i[j, 0], thermal_i[j, 1], thermal_i[j, 2], thermal_i[j, 3])
        for n in range(4):
            xi[n] = xs[n]
        for n in range(9):
            th[n] = ths[n]
        for n in range(LAW_STATE):
            state_i[n] = des[n]
        law.u_prev[i, 0], law.u_prev[i, 1] = up


def _control_at(k: int, x: Array, amplitude: Array, frequency: Array, phase: Array, c1: Array, theta: Array,
                state: Array, gains: Array, dt: float, out: Array) -> None:
    """Write u_k into out for x_k at t_k = k·dt and move the law's state: the controller node's step.

    The template of ``law_controller`` (LAW_STEP, LAW_STATE constants): the reference, the error signals
    and the law's step kernel in one call.
    """
    err = np.empty(ERRORS)
    error_signals_at(k, dt, x, amplitude, frequency, phase, c1, err)
    s = to_fixed_tuple(state, LAW_STATE)
    out[0], out[1], s = LAW_STEP(x, err, theta, s, gains, dt)
    for n in range(LAW_STATE):
        state[n] = s[n]


_PACKAGE_ROOT = Path(__file__).resolve().parents[2]


def _cacheable(fn: Any) -> bool:
    """True if ``fn`` (a kernel) is defined in the math layers, whose digest names the cache directory.

    numba checks only the file of the template; a law defined elsewhere (a test, a user's module) is
    compiled anew in each process, so that an edit of it is never hidden by a stale cache.
    """
    try:
        path = Path(inspect.getfile(getattr(fn, "py_func", fn))).resolve()
    except TypeError:
        return False
    return any(path.is_relative_to(_PACKAGE_ROOT / d) for d in MATH_DIRS)


def _specialise(template: Any, name: str, cache: bool, **constants: object) -> Any:
    """``template`` compiled with its module's globals and ``constants`` as compile-time constants."""
    namespace = dict(template.__globals__)
    namespace.update(constants)
    fn = types.FunctionType(template.__code__, namespace, name, template.__defaults__, template.__closure__)
    fn.__qualname__ = name  # numba names a cache file by it: one per specialisation
    fn.__doc__, fn.__module__ = template.__doc__, template.__module__
    return numba.njit(cache=cache, fastmath=False, nogil=True)(fn)


_LOOPS: dict[tuple[str, Any, int, int], Any] = {}
"""The compiled specialisations: (kind, step kernel, state size, estimator code) → dispatcher."""


def law_loop(law: ControlLaw, estimator: int) -> Any:
    """The compiled ``advance`` of ``law`` with ``estimator`` (an ``EstimatorCode``), built once per pair."""
    key = ("advance", law.step, law.state_size, int(estimator))
    if key not in _LOOPS:
        _LOOPS[key] = _specialise(_advance, f"advance_{law.name}_{EstimatorCode(estimator).name.lower()}",
                                  _cacheable(law.step), LAW_STEP=law.step, LAW_STATE=law.state_size,
                                  ESTIMATOR=EstimatorCode(estimator))
    return _LOOPS[key]


def law_controller(law: ControlLaw) -> Any:
    """The compiled per-message step of ``law`` (``_control_at``), built once per law."""
    key = ("control", law.step, law.state_size, 0)
    if key not in _LOOPS:
        _LOOPS[key] = _specialise(_control_at, f"control_at_{law.name}", _cacheable(law.step), LAW_STEP=law.step,
                                  LAW_STATE=law.state_size)
    return _LOOPS[key]
