"""The closed loop compiled: a chunk of steps for N members (a single run is N = 1).

``advance`` runs steps k0 … k1 − 1 of every member with the kernels the nodes call per
message, in the nodes' order: the controller reads x_k and θ_k (``control_step``), the
estimator moves θ_k → θ_{k+1} from x_k (and u_{k−1}), the plant integrates x_k → x_{k+1}
under u_k + d_k held plus the thermal noise L z_k (``plant_step``, its matrices recomputed when
Ω_z(t_k) changes). The inputs that are data, not laws — the reference table, the draws and the true
rate of the chunk — are tabulated by the caller (``gyro_sim.loop.chunks``), so a member's
bits do not depend on the chunk length or on the other members.

Every step also updates the running metrics of ``METRIC_FIELDS`` and, if asked, the running
mean of Ω̂_z over a number of steps, so that a run of 10⁹ steps needs O(chunk) memory.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.adaptive import GRADIENT, gradient
from gyro_estimator.demodulator import DEMODULATOR, QUADRATURE_INDEX, demodulated, demodulator_step
from gyro_estimator.least_squares import LEAST_SQUARES, least_squares_output, least_squares_stddev, least_squares_step
from gyro_sim.core.compiled import inline_kernel, kernel
from gyro_sim.core.error_signals import errors_of
from gyro_sim.core.model import NO_STDDEV, OMEGA_INDEX
from gyro_sim.core.plant import plant_matrices, propagate, thermal_kick
from gyro_sim.loop.controller import control_step

NO_ESTIMATOR = 0
"""Estimator code of a law without adaptation (the dull law)."""

METRIC_FIELDS = ("sum_e1_x", "sum_e1_y", "tail_sum_e1_x", "tail_sum_e1_y", "max_e1_x", "max_e1_y",
                 "outside_x", "outside_y", "peak_u_x", "peak_u_y", "omega_outside", "diverged_at")
"""The running metrics per member: Σ e1², Σ e1² from ``tail_start`` on, max |e1|, the last step with
|e1| ≥ band (−1: none), max |u|, the last step with |Ω̂_z − Ω_z| ≥ its band, the first step whose
|x| left ``max_state`` or was not finite (−1: none)."""
_SUM, _TAIL, _MAX, _OUT, _PEAK, _OMEGA_OUT, _DIVERGED = 0, 2, 4, 6, 8, 10, 11


@inline_kernel
def _is_larger(a: float, current: float) -> bool:
    """Should ``a`` replace ``current`` as a running maximum (NaN propagates, as np.maximum's)?"""
    return a > current or a != a


@kernel
def advance(k0: int, k1: int, steps: int, dt: float, substeps: int,
            x: NDArray[np.float64], theta: NDArray[np.float64], delta: NDArray[np.float64],
            u_prev: NDArray[np.float64], sd: NDArray[np.float64], phi: NDArray[np.float64],
            gamma: NDArray[np.float64], rate: NDArray[np.float64],
            damping: NDArray[np.float64], stiffness: NDArray[np.float64],
            rates: NDArray[np.float64], disturbance: NDArray[np.float64], thermal: NDArray[np.float64],
            noise_factor: NDArray[np.float64], offsets: NDArray[np.float64], offset: NDArray[np.float64],
            drift_coefficients: NDArray[np.float64], reference: NDArray[np.float64],
            law: int, c1: NDArray[np.float64], c2: NDArray[np.float64], rho: NDArray[np.float64],
            boundary_layer: NDArray[np.float64], correction_gamma: NDArray[np.float64], corrected: bool,
            drive: NDArray[np.float64], estimator: int, adaptation_gamma: NDArray[np.float64],
            ls_info: NDArray[np.float64], ls_rhs: NDArray[np.float64], ls_cov: NDArray[np.float64],
            ls_last: NDArray[np.float64], ls_scalars: NDArray[np.float64], ls_jumps: NDArray[np.int64],
            ls_theta0: NDArray[np.float64], ls_prior_diag: NDArray[np.float64], ls_scale: NDArray[np.float64],
            ls_settings: NDArray[np.float64], ls_work: NDArray[np.float64], ls_out_sums: NDArray[np.float64],
            demodulator: NDArray[np.float64], demodulator_settings: NDArray[np.float64],
            record: bool, state_out: NDArray[np.float64], control_out: NDArray[np.float64],
            estimates_out: NDArray[np.float64], stddev_out: NDArray[np.float64], output_out: NDArray[np.float64],
            metrics: NDArray[np.float64], tail_start: int, band: float, omega_band: NDArray[np.float64],
            omega_true: NDArray[np.float64], max_state: float, final_theta: NDArray[np.float64],
            mean_every: int, omega_sum: NDArray[np.float64], omega_count: NDArray[np.int64],
            omega_means: NDArray[np.float64], means_written: NDArray[np.int64]) -> None:
    """Run steps k0 … k1 − 1 of every member i (arrays with a leading member axis).

    Per member, carried from chunk to chunk: ``x`` (4), ``theta`` θ_k (9), ``delta`` the controller's state (9: δ,
    or the force-to-rebalance loop's with its gains ``drive``), ``u_prev`` u_{k−1} (2), ``sd`` 1σ of θ_k (9), the
    RK4 pair ``phi``/``gamma`` for Ω_z = ``rate``, the estimator's arrays (``ls_*``, see ``LeastSquaresState``;
    ``demodulator`` with its settings, its model the initial estimate ``ls_theta0``), ``metrics``
    (``METRIC_FIELDS``) and the running mean of Ω̂_z. Per chunk (index k − k0): ``rates`` Ω_z(t_k) (empty second
    axis: constant), ``disturbance`` d_k, ``thermal`` z_k (empty second axis: no thermal noise; w_k = L z_k with L =
    ``noise_factor``), ``offsets`` the temperature drift's ΔT_k (empty second axis: none; ``offset`` holds each
    member's current one, ``drift_coefficients`` its c_k, c_q, c_d), ``reference`` (q_d, q̇_d, q̈_d) at t_k (shared
    by all members). With ``record`` the chunk's x_k, u_k, θ_k, 1σ and the rate output o_k with its 1σ go to the
    ``*_out`` arrays (index k − k0). Every ``mean_every`` steps the rate output o_k after the data through x_k goes
    to ``omega_means`` with its 1σ: least squares' and the demodulator's output at the interval's last step, the
    gradient law's Ω̂_z averaged over the interval.
    """
    members = x.shape[0]
    time_varying = rates.shape[1] > 0
    noisy = thermal.shape[1] > 0
    drifting = offsets.shape[1] > 0
    for i in range(members):
        # The member's views, taken once: a view costs a reference count inside the step loop.
        xi, th, de, sdi, met = x[i], theta[i], delta[i], sd[i], metrics[i]
        c1i, c2i, rho_i, layer_i, corr_i, adapt_i = c1[i], c2[i], rho[i], boundary_layer[i], correction_gamma[i], \
            adaptation_gamma[i]
        phi_i, gamma_i, dist_i, thermal_i, factor_i = phi[i], gamma[i], disturbance[i], thermal[i], noise_factor[i]
        info_i, rhs_i, cov_i, last_i, scalars_i, jumps_i = ls_info[i], ls_rhs[i], ls_cov[i], ls_last[i], \
            ls_scalars[i], ls_jumps[i]
        theta0_i, prior_i, scale_i, work_i, out_i = ls_theta0[i], ls_prior_diag[i], ls_scale[i], ls_work[i], \
            ls_out_sums[i]
        drive_i, demod_i, demod_settings_i = drive[i], demodulator[i], demodulator_settings[i]
        demodulated_i = np.empty(4)
        # x_k and θ_k live in tuples (registers) through the chunk, and in the arrays between chunks.
        xs = (xi[0], xi[1], xi[2], xi[3])
        ths = (th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7], th[8])
        des = (de[0], de[1], de[2], de[3], de[4], de[5], de[6], de[7], de[8])
        up = (u_prev[i, 0], u_prev[i, 1])
        for k in range(k0, k1):
            j = k - k0
            ref = (reference[j, 0], reference[j, 1], reference[j, 2], reference[j, 3], reference[j, 4],
                   reference[j, 5])
            err = errors_of(xs, ref, c1i)
            ux, uy, des = control_step(law, xs, err, ths, des, c2i, rho_i, layer_i, corr_i, corrected, drive_i, dt)
            omega_now = rates[i, j] if time_varying else omega_true[i]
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
            if estimator != NO_ESTIMATOR and abs(ths[6] - omega_now) >= omega_band[i]:
                met[_OMEGA_OUT] = k
            norm = np.sqrt(xs[0] * xs[0] + xs[1] * xs[1] + xs[2] * xs[2] + xs[3] * xs[3])
            if not norm <= max_state and met[_DIVERGED] < 0.0:
                met[_DIVERGED] = k
            if record:
                for n in range(4):
                    state_out[i, j, n] = xs[n]
                control_out[i, j, 0], control_out[i, j, 1] = ux, uy
                for n in range(9):
                    estimates_out[i, j, n] = ths[n]
                stddev_out[i, j] = sdi
            if k == steps - 1:
                for n in range(9):
                    final_theta[i, n] = ths[n]
            if estimator == GRADIENT:
                ths = gradient(ths, xs, err[4], err[5], adapt_i, dt)
            elif estimator == LEAST_SQUARES:
                for n in range(4):
                    xi[n] = xs[n]
                least_squares_step(info_i, rhs_i, th, cov_i, last_i, scalars_i, jumps_i, theta0_i, prior_i, scale_i,
                                   ls_settings, xi, up[0], up[1], k > 0, dt, work_i, out_i)
                ths = (th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7], th[8])
                if record:
                    least_squares_stddev(info_i, rhs_i, th, cov_i, scalars_i, ls_settings, sdi)
            elif estimator == DEMODULATOR:
                for n in range(4):
                    xi[n] = xs[n]
                demodulator_step(demod_i, xi, up[0], up[1], k > 0, dt, demod_settings_i, demodulated_i)
                ths = demodulated(theta0_i, demodulated_i)  # the model: the initial estimate
                sdi[QUADRATURE_INDEX], sdi[OMEGA_INDEX] = demodulated_i[3], demodulated_i[2]
            if estimator != NO_ESTIMATOR and (record or mean_every > 0):
                # the rate output after the data through x_k, as the estimator node publishes it: least
                # squares' output sampled at the interval's end (its memory is the anti-alias filter), the
                # gradient law's Ω̂_z averaged over the interval (it carries the drive's ripple)
                if mean_every > 0:
                    omega_count[i] += 1
                due = mean_every > 0 and omega_count[i] == mean_every
                o_rate, o_sd = ths[6], NO_STDDEV
                if estimator == LEAST_SQUARES:
                    if record or due:
                        o_rate, o_sd = least_squares_output(info_i, rhs_i, th, cov_i, scalars_i, ls_settings, out_i,
                                                            theta0_i, prior_i, scale_i, work_i)
                    sample = o_rate
                elif estimator == DEMODULATOR:
                    o_sd = sdi[OMEGA_INDEX]
                    sample = o_rate
                else:
                    if mean_every > 0:
                        omega_sum[i] += o_rate
                    sample = omega_sum[i] / mean_every if due else 0.0
                if record:
                    output_out[i, j, 0], output_out[i, j, 1] = o_rate, o_sd
                if due:
                    omega_means[i, means_written[i], 0] = sample
                    omega_means[i, means_written[i], 1] = o_sd
                    means_written[i] += 1
                    omega_sum[i], omega_count[i] = 0.0, 0
            up = (ux, uy)
            changed = False
            if time_varying and rates[i, j] != rate[i]:
                rate[i], changed = rates[i, j], True
            if drifting and offsets[i, j] != offset[i]:
                offset[i], changed = offsets[i, j], True
            if changed:
                phi_i[:], gamma_i[:] = plant_matrices(damping[i], stiffness[i], drift_coefficients[i], offset[i],
                                                      drifting, rate[i], dt, substeps)
            xs = propagate(phi_i, gamma_i, xs, ux + dist_i[j, 0], uy + dist_i[j, 1])
            if noisy:
                xs = thermal_kick(xs, factor_i, thermal_i[j, 0], thermal_i[j, 1], thermal_i[j, 2], thermal_i[j, 3])
        for n in range(4):
            xi[n] = xs[n]
        for n in range(9):
            th[n], de[n] = ths[n], des[n]
        u_prev[i, 0], u_prev[i, 1] = up
