"""The Cramér–Rao bound of a run: what its recorded regressors and noise level allow at best.

The sampled-data equations of ``gyro_estimator.least_squares`` are linear in θ with white
Gaussian errors of std σ = ``disturbance.noise_std`` (one sample held per control period),
so the Fisher information of θ given the recorded run is Σ Φ_kᵀ Φ_k / σ² and no unbiased
estimator has a smaller covariance than its inverse. A step in the disturbance is modelled
as it is configured: d̄ before and d̄ after ``disturbance.step_time`` are two unknowns.
Thermal noise (``noise.temperature``) adds its velocity-increment variance S/h per equation
(the mean of S_xx and S_yy; its small x–y correlation and the noise of the position
increments are left out). That is the bound of this regression; the limit of the data
under thermal noise is ``thermal_arw_limit`` (docs/thermal.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_controller.laws import LawCode
from gyro_estimator.least_squares import PARAMETERS, fisher_information, regressors
from gyro_sim.core.model import Matrix, PlantParameters, Vector
from gyro_sim.core.readout import READOUT_LEVELS, arw_limit_with_readout, drive_lines, dynamic_stiffness
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR, arw_limit
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig


@dataclass(frozen=True)
class Bound:
    """The bound, or why there is none.

    Attributes:
        stddev: 1σ bound of each entry of θ (D, K, Ω_z, and d̄ after the step), or None.
        reason: Why ``stddev`` is None ('' otherwise).
        periods: Control periods the bound is computed from.
    """

    stddev: Vector | None
    reason: str
    periods: int


def cramer_rao(traj: Trajectory, cfg: LoopConfig) -> Bound:
    """The Cramér–Rao bound of θ for the recorded trajectory ``traj`` of ``cfg``."""
    spec = cfg.disturbance
    if cfg.readout is not None:
        return Bound(None, "the loop reads a pick-off: the ARW limit with it is the measured model's bound", 0)
    if cfg.rate.kind != "constant":
        return Bound(None, f"the rate is not constant (profile '{cfg.rate.kind}')", 0)
    if spec.sample_steps != 1:
        return Bound(None, "the disturbance is held over several periods (its samples are not white)", 0)
    state = traj.state  # x_0 … x_{N−1}: what a bag holds (x_N is not recorded)
    periods = len(state) - 1
    if periods < PARAMETERS:
        return Bound(None, "too few periods", periods)
    variance = spec.noise_std**2
    if cfg.thermal is not None:
        variance += float(np.trace(cfg.thermal.psd)) / 2.0 / cfg.dt
    if variance == 0.0:
        return Bound(np.zeros(PARAMETERS), "", periods)
    phi, _ = regressors(state, traj.control, cfg.dt)
    k_step = spec.step_index(cfg.dt)
    if any(spec.step_amplitude) and 0 < k_step < periods:
        after = np.zeros((periods, 2, 2))
        after[k_step:, 0, 0] = after[k_step:, 1, 1] = 1.0
        before = phi[:, :, 7:].copy()
        before[k_step:] = 0.0
        phi = np.concatenate([phi[:, :, :7], before, after], axis=2)  # d̄ before, d̄ after: the last two
    info = fisher_information(phi, float(np.sqrt(variance)))
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return Bound(None, "the regressors are not persistently exciting (singular information)", periods)
    sd = np.sqrt(np.diag(cov))
    return Bound(np.concatenate([sd[:7], sd[-2:]]), "", periods)


def drive(cfg: LoopConfig, plant: PlantParameters | None = None) -> tuple[Vector, Vector, Vector]:
    """(A, ω, φ) of the drive: the reference's, or law ftr's x axis alone.

    Law ftr drives at amplitude ``ftr.amplitude`` and the resonance √K_xx of ``plant`` (default the true
    plant, where the PLL holds it; the nominal one for what a model of the nominal plant expects).
    """
    if cfg.law.code == LawCode.FTR:
        resonance = np.sqrt((cfg.plant if plant is None else plant).stiffness[0, 0])
        return np.array([cfg.drive.amplitude, 0.0]), np.array([resonance, 0.0]), np.zeros(2)
    ref = cfg.reference
    return ref.amplitude, ref.frequency, ref.phase


def thermal_arw_limit(cfg: LoopConfig) -> float | None:
    """The thermal ARW limit N [rad/√s] of ``cfg``'s device and drive (``arw_limit``), or None at T = 0."""
    if cfg.thermal is None:
        return None
    return arw_limit(*drive(cfg), cfg.thermal.psd, cfg.physical)


def readout_arw_limit(cfg: LoopConfig, position_noise: float) -> float | None:
    """The ARW limit N [rad/√s] of ``cfg``'s device and drive with a pick-off of ``position_noise`` [m/√Hz].

    The run's force noise (thermal, and its drive noise if any: ``force_psd``) and white readout noise per
    axis (``arw_limit_with_readout``); None with neither.
    """
    psd = force_psd(cfg)
    if not psd.any() and position_noise == 0.0:
        return None
    return arw_limit_with_readout(*drive(cfg), psd, cfg.plant, cfg.physical, position_noise)


def force_psd(cfg: LoopConfig) -> Matrix:
    """The two-sided force noise PSD per mass of the run (2×2): thermal, plus the drive noise's if any."""
    psd = np.zeros((2, 2)) if cfg.thermal is None else cfg.thermal.psd.copy()
    if cfg.actuator is not None and cfg.actuator.noise > 0.0:
        psd = psd + cfg.actuator.force_psd(drive_mean_square(cfg), cfg.physical)
    return psd


def drive_mean_square(cfg: LoopConfig) -> Vector:
    """⟨u_i²⟩ per axis of the force that holds the drive on the true plant: Σ_lines |(Z Q)_i|²/2 (model units)."""
    total = np.zeros(2)
    for omega, q in drive_lines(*drive(cfg)):
        total += np.abs(dynamic_stiffness(cfg.plant, omega) @ q) ** 2 / 2.0
    return total


def run_arw_limit(cfg: LoopConfig) -> float | None:
    """The ARW limit N [rad/√s] of the run as it is: thermal noise, its pick-off (noise and ADC) and its drive noise.

    The drive noise as white force noise of the drive force's mean square (``Actuator.force_psd``); None if
    the run has no noise at all.
    """
    return readout_arw_limit(cfg, 0.0 if cfg.readout is None else cfg.readout.asd(cfg.physical, cfg.dt))


def limit_name(cfg: LoopConfig) -> str:
    """What ``run_arw_limit`` is the limit of, in words."""
    temperature = f"{cfg.thermal.temperature:g} K" if cfg.thermal is not None else "0 K"
    parts = []
    if cfg.readout is not None:
        parts.append(f"through the pick-off ({cfg.readout.asd(cfg.physical, cfg.dt):.3g} m/√Hz)")
    if cfg.actuator is not None and cfg.actuator.noise > 0.0:
        parts.append(f"with the drive noise ({cfg.actuator.noise:.3g}/√Hz)")
    if not parts:
        return f"thermal ARW limit at {temperature}"
    return f"ARW limit at {temperature} " + " and ".join(parts)


def pickoff_limits(cfg: LoopConfig) -> list[tuple[float, float]]:
    """(q_n [m/√Hz], ARW limit [°/√h]) at the pick-off levels of ``READOUT_LEVELS`` past 0, thermal noise included."""
    return [(q, float(readout_arw_limit(cfg, q) or 0.0) * DEG_PER_ROOT_HOUR) for q in READOUT_LEVELS[1:]]


def format_pickoff_limits(limits: list[tuple[float, float]]) -> str:
    """One line: what the limit becomes once the loop reads the mass through a pick-off (docs/electronics.md)."""
    levels = ", ".join(f"{q:g} m/√Hz {n:.3g}" for q, n in limits)
    return f"the limit with a pick-off of {levels} °/√h (this loop reads the exact state: docs/electronics.md)"
