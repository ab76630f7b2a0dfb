"""The Kalman filter's arrays for N members (``gyro_estimator.kalman``): prior, noise model, memory, pick-off."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gyro_controller.laws import LawCode
from gyro_estimator.kalman import (
    CALIBRATED_DELAY,
    DELAY_X,
    DELAY_Y,
    HALF_CODES,
    LSB,
    OMEGA,
    SETTINGS,
    SIGMA,
    STATES,
    THETA0,
    THETA_WALK,
    VARIANCE,
    KalmanEstimator,
    KalmanState,
)
from gyro_sim.core.model import DAMPING_COUPLING_INDEX, OMEGA_INDEX, to_vector
from gyro_sim.core.parameters import as_bool, as_float, as_floats
from gyro_sim.core.plant import rk4_matrices
from gyro_sim.core.readout import drive_lines, fisher_rate, quantiser, readout_psd
from gyro_sim.core.thermal import ThermalNoise
from gyro_sim.loop.bound import drive
from gyro_sim.loop.config import LoopConfig


def kalman_state(cfgs: Sequence[LoopConfig]) -> KalmanState:
    """The filters of ``cfgs`` at step 0 (empty arrays for members without a pick-off).

    - s_0 = [the initial state (known at power-up), θ̂_0 = ``initial_estimate``]; P_0: 0 on the state,
      ``kalman.prior_stddev`` on θ (each D, K entry relative to its nominal value).
    - Law ftr drives x alone and holds y at zero: D_xy and Ω_z act as the one coefficient D_xy + 2Ω_z of ẋ
      on y, so the filter keeps the nominal D̂_xy (its prior 0), as the demodulator does, and reads
      Ω_z + (D_xy − D0_xy)/2, the loop's zero-rate output. (With D_xy free it took the rate's slow part
      into D̂_xy: ARW 1.4 × the limit at 1e-14 m/√Hz.)
    - ``kalman.matched_modes``: the prior errors of K_xx and K_yy fully correlated (a matched device: its K_yy
      is identified with K_xx from the drive; law ftr at rest holds y at zero and identified it to 1–5 % only,
      which cost a matched device up to half its efficiency). The drift's walks on them stay independent: their
      difference's 1σ over 100 s of 0.1 K is ~1e-5 of K.
    - Q: the thermal covariance of the *nominal* plant (the filter knows the temperature, not the true
      damping) plus, for white disturbance samples, σ_d²·Γ Γᵀ.
    - The walk of Ω_z a period, h/(I·T²), gives the filter the memory T = ``estimator.output_time``: I is
      the Fisher information rate of Ω_z of the nominal plant's drive under its thermal and pick-off noise
      (``fisher_rate``; law ftr's at the nominal resonance, which its model expects), so the filter's gain
      settles at 1/T.
    - With the temperature drift on, the entries it moves walk as the Gauss–Markov ΔT's increments move
      them, 2σ²h/τ a period (``drift_walks``; an upper bound where the die low-passes ΔT): without them the
      filter's constant K̂ left FTR at rest with 0.1 K of drift at 0.66 of its limit over 30 s (1.04 with).
    """
    n = len(cfgs)
    if cfgs[0].readout is None:
        return KalmanState(np.zeros((n, 0)), np.zeros((n, 0, 0)), np.zeros((n, 0, 0)), np.zeros((n, SETTINGS)),
                           np.zeros(n), np.zeros((n, 0, 0)))
    mean, cov = np.zeros((n, STATES)), np.zeros((n, STATES, STATES))
    process, settings, variance = np.zeros((n, 4, 4)), np.zeros((n, SETTINGS)), np.zeros(n)
    for i, c in enumerate(cfgs):
        pick = c.readout
        assert pick is not None  # shared (batch_key)
        mean[i, :4], mean[i, THETA0:] = c.initial_state, to_vector(c.initial_estimate)
        relative_d, relative_k, omega_sd, force_sd = as_floats(c.values["kalman.prior_stddev"])
        nominal = np.array(to_vector(c.nominal))
        prior = np.concatenate([relative_d * np.abs(nominal[:3]), relative_k * np.abs(nominal[3:6]),
                                [omega_sd, force_sd, force_sd]])
        if c.law.code == LawCode.FTR:
            prior[DAMPING_COUPLING_INDEX] = 0.0
        cov[i, THETA0:, THETA0:] = np.diag(prior**2)
        if as_bool(c.values["kalman.matched_modes"]):  # K_yy's error is K_xx's: the drive identifies both
            kxx, kyy = THETA0 + 3, THETA0 + 5
            cov[i, kxx, kyy] = cov[i, kyy, kxx] = prior[3] * prior[5]
        psd = np.zeros((2, 2))
        if c.thermal is not None:
            noise = ThermalNoise.of(c.nominal, c.physical, c.thermal.temperature, c.dt, c.thermal.seed)
            process[i] = noise.factor @ noise.factor.T
            psd = noise.psd
        if c.disturbance.noise_std > 0.0 and c.disturbance.sample_steps == 1:
            _, gamma = rk4_matrices(c.nominal, c.dt, c.substeps)
            process[i] += c.disturbance.noise_std**2 * gamma @ gamma.T
            psd = psd + c.disturbance.noise_std**2 * c.dt * np.eye(2)
        r = readout_psd(pick.asd(c.physical, c.dt), c.physical)
        info = fisher_rate(drive_lines(*drive(c, c.nominal)), psd, c.nominal, r)
        memory = as_float(c.values["estimator.output_time"])
        settings[i] = pick_off_settings(c)
        variance[i] = cov[i, OMEGA, OMEGA]
        settings[i, THETA_WALK:] = drift_walks(c)
        settings[i, THETA_WALK + OMEGA_INDEX] = c.dt / (info * memory**2) if info > 0.0 else 0.0
    return KalmanState(mean, cov, process, settings, variance, np.zeros((n, 4, STATES)))


def pick_off_settings(cfg: LoopConfig) -> NDArray[np.float64]:
    """The settings of ``cfg``'s pick-off as the filter holds them (``VARIANCE`` … ``CALIBRATED_DELAY``; walks 0).

    The plant node reads its σ, ADC and delays from them too, so both sides of the pick-off use the same numbers.
    """
    pick, out = cfg.readout, np.zeros(SETTINGS)
    if pick is None:
        return out
    out[VARIANCE] = pick.variance(cfg.physical, cfg.dt)
    out[SIGMA] = pick.sigma(cfg.physical, cfg.dt)
    out[LSB] = pick.lsb(cfg.physical)
    out[HALF_CODES] = quantiser(pick.bits, pick.full_scale)[1]
    out[DELAY_X] = pick.delay * cfg.physical.omega0
    out[DELAY_Y] = (pick.delay + pick.delay_mismatch) * cfg.physical.omega0
    out[CALIBRATED_DELAY] = (pick.delay + pick.delay_error) * cfg.physical.omega0
    return out


def kalman_filter(cfg: LoopConfig) -> KalmanEstimator:
    """The filter of ``cfg`` as the estimator node runs it (``kalman_state`` of one member)."""
    drive_sigma = cfg.actuator.sigma(cfg.physical, cfg.dt) if cfg.actuator is not None else 0.0
    return KalmanEstimator(kalman_state([cfg]), cfg.dt, cfg.substeps, drive_sigma * drive_sigma)


def drift_walks(cfg: LoopConfig) -> NDArray[np.float64]:
    """The random walk a period of each entry of θ that the temperature drift moves (zeros without drift).

    ΔT's increments over a period h [s] have the variance 2σ²h/τ (σ = ``drift.temperature_std``, τ =
    ``drift.time_constant``); K_xx, K_yy move by c_k·K0 per kelvin, K_xy by c_q·K0_xy, D_xy by c_d·D0_xy
    (``gyro_sim.core.drift``; the nominal's entries scale them), D_xy not for law ftr, whose filter holds it.
    """
    walks = np.zeros(9)
    drift = cfg.drift
    if drift is None:
        return walks
    per_period = 2.0 * drift.temperature_std**2 * (cfg.dt / cfg.physical.omega0) / drift.time_constant
    c_k, c_q, c_d = drift.coefficients
    k, d = cfg.nominal.stiffness, cfg.nominal.damping
    walks[3], walks[4], walks[5] = ((c_k * k[0, 0]) ** 2, (c_q * k[0, 1]) ** 2, (c_k * k[1, 1]) ** 2)
    if cfg.law.code != LawCode.FTR:
        walks[DAMPING_COUPLING_INDEX] = (c_d * d[0, 1]) ** 2
    return walks * per_period
