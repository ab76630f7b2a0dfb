"""Metrics of one run: tracking error, control effort and the parameter estimates."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gyro_controller.laws import LawCode
from gyro_sim.core.model import ESTIMATE_NAMES, OMEGA_INDEX, Matrix, Vector, to_vector
from gyro_sim.core.parameters import as_float
from gyro_sim.core.signals import sine_response
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.bound import cramer_rao, format_pickoff_limits, limit_name, pickoff_limits, run_arw_limit
from gyro_sim.loop.config import LoopConfig

SETTLING_BAND = 0.02
"""|e1| band for the settling time: 2 % of the unit reference amplitude."""
OMEGA_SETTLING = 0.01
"""Ω̂ settles when it stays within 1 % of the true rate (or 2× the bound, if that is wider)."""
LOCK_BANDS = (1e-3, 1e-4, 1e-2)
"""The drive (law ftr) is locked when |Â/A − 1|, |ω/√K_xx − 1| and |phase of u_x against ẋ| [rad] stay
within these."""

Pair = list[float]
"""A value per axis, [x, y]."""


@dataclass(frozen=True)
class AfterStep:
    """e1 from the disturbance step on (``time``, non-dimensional), per axis."""

    time: float
    rms_e1: Pair
    max_e1: Pair


@dataclass(frozen=True)
class SineResponse:
    """Ω̂ against a sine rate over the run's second half: amplitude ratio and phase [°] at ``frequency_hz``."""

    frequency_hz: float
    amplitude_ratio: float
    phase_deg: float


@dataclass(frozen=True)
class RateMetrics:
    """The final angular-rate estimate Ω̂ against the truth (non-dimensional, rad/s, deg/s).

    ``stddev_rad_s`` is the estimator's own 1σ (None if it states none), ``bound_rad_s`` the Cramér–Rao
    bound (None where there is none); Ω̂ settles within ``settling_band_rad_s`` at ``settling_time``.
    """

    estimate: float
    true: float
    estimate_rad_s: float
    estimate_deg_s: float
    true_rad_s: float
    relative_error: float
    error_rad_s: float
    stddev_rad_s: float | None
    bound_rad_s: float | None
    settling_time: float
    settling_band_rad_s: float


@dataclass(frozen=True)
class ThermalMetrics:
    """The thermal ARW limit at ``temperature_k`` and the 1σ it allows after the run.

    ``efficiency``: that 1σ over the estimator's final one (None without a 1σ).
    """

    temperature_k: float
    arw_limit_rad_sqrt_s: float
    arw_limit_deg_sqrt_h: float
    stddev_limit_rad_s: float
    efficiency: float | None
    pickoff_limits_deg_sqrt_h: list[tuple[float, float]]
    """(q_n [m/√Hz], the ARW limit [°/√h] with a pick-off of q_n): what the perfect sensors hide (empty: the
    run has its pick-off, in the limit)."""
    name: str = "thermal limit"
    """What the limit is of (``limit_name``)."""


@dataclass(frozen=True)
class DriveMetrics:
    """The force-to-rebalance drive's start-up (``drive_startup`` without its series)."""

    lock_time: float
    lock_bands: list[float]
    resonance: float
    final_amplitude_error: float
    final_frequency_error: float
    final_phase_error_rad: float


@dataclass(frozen=True)
class EstimateMetrics:
    """The final estimates against the truth, by estimate name (``ESTIMATE_NAMES``), and Ω̂'s metrics.

    ``estimate_errors`` are relative (NaN where the truth is 0), ``absolute_errors`` not; ``final_stddev``
    is the estimator's 1σ (None if it states none), ``bound`` the Cramér–Rao bound (None: ``bound_note``).
    """

    rate_sine: SineResponse | None
    final_estimates: dict[str, float]
    true_values: dict[str, float]
    estimate_errors: dict[str, float]
    absolute_errors: dict[str, float]
    final_stddev: dict[str, float] | None
    bound: dict[str, float] | None
    bound_note: str
    omega_z: RateMetrics
    thermal: ThermalMetrics | None


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run (``summarize``); e1 = q − q_d, non-dimensional, per axis [x, y].

    ``first_step`` > 0: a recorder that joined late. ``after_step``: only with a disturbance step,
    ``estimates``: only for adaptive laws, ``drive``: only for law ftr.
    """

    steps: int
    first_step: int
    dt: float
    rms_e1: Pair
    max_e1: Pair
    rms_e1_last_quarter: Pair
    max_e1_last_quarter: Pair
    settling_time: Pair
    settling_band: float
    overshoot: Pair
    peak_u: Pair
    after_step: AfterStep | None
    estimates: EstimateMetrics | None
    drive: DriveMetrics | None

    def require_estimates(self) -> EstimateMetrics:
        """``estimates`` of a run that must have them (ValueError for a law without estimator)."""
        if self.estimates is None:
            raise ValueError("the run has no estimates: its law uses no estimator")
        return self.estimates

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, flat: the estimate metrics at the top level; absent parts left out."""
        out = asdict(self)
        for part in ("after_step", "drive"):
            if out[part] is None:
                del out[part]
        estimates = out.pop("estimates")
        return out | (estimates or {})


def tracking_error(traj: Trajectory, cfg: LoopConfig) -> NDArray[np.float64]:
    """Return e1 = q − q_d at every step, shape (N, 2)."""
    return traj.state[:, :2] - cfg.reference.at(traj.time).position


def settling_time(time: NDArray[np.float64], error: NDArray[np.float64], band: float = SETTLING_BAND) -> float:
    """First time after which |error| stays below ``band``; NaN if it never does."""
    outside = np.flatnonzero(np.abs(error) >= band)
    if outside.size == 0:
        return float(time[0])
    if outside[-1] == len(time) - 1:
        return float("nan")
    return float(time[outside[-1] + 1])


def overshoot(error: NDArray[np.float64]) -> float:
    """Largest excursion of ``error`` past zero, opposite to its initial sign (0 if none)."""
    sign = np.sign(error[0]) or 1.0
    return float(max(0.0, (-sign * error).max()))


def _rms(a: NDArray[np.float64]) -> list[float]:
    rms: list[float] = np.sqrt(np.mean(a * a, axis=0)).tolist()
    return rms


def summarize(traj: Trajectory, cfg: LoopConfig) -> RunMetrics:
    """Return the run's metrics (settling band ``SETTLING_BAND``)."""
    e1 = tracking_error(traj, cfg)
    tail = e1[3 * len(e1) // 4 :]
    first = int(round(traj.time[0] / cfg.dt)) if len(traj.time) else 0  # > 0: a recorder that joined late
    after_step = None
    step_from = max(cfg.disturbance.step_index(cfg.dt) - first, 0)
    if any(cfg.disturbance.step_amplitude) and step_from < len(e1):
        after = e1[step_from:]
        after_step = AfterStep(cfg.disturbance.step_time, _rms(after), np.abs(after).max(axis=0).tolist())
    drive = None
    if cfg.law.code == LawCode.FTR:
        drive = DriveMetrics(**{k: v for k, v in drive_startup(traj, cfg).items() if k != "series"})
    return RunMetrics(
        steps=len(traj.time), first_step=first, dt=cfg.dt,
        rms_e1=_rms(e1), max_e1=np.abs(e1).max(axis=0).tolist(),
        rms_e1_last_quarter=_rms(tail), max_e1_last_quarter=np.abs(tail).max(axis=0).tolist(),
        settling_time=[settling_time(traj.time, e1[:, i]) for i in range(2)], settling_band=SETTLING_BAND,
        overshoot=[overshoot(e1[:, i]) for i in range(2)], peak_u=np.abs(traj.control).max(axis=0).tolist(),
        after_step=after_step,
        estimates=None if traj.estimates is None else _estimate_metrics(traj, traj.estimates, cfg),
        drive=drive)


def drive_startup(traj: Trajectory, cfg: LoopConfig) -> dict[str, Any]:
    """The force-to-rebalance drive's start-up, drive period by drive period (whole periods of √K_xx).

    Per period: the amplitude Â = √(x² + (ẋ/ω_r)²) at its end, the frequency (the phase atan2(x ω_r, ẋ)
    advanced over it, unwrapped) and the phase of u_x against ẋ, atan2(ω_r⟨u_x x⟩, ⟨u_x ẋ⟩) (0 at
    resonance; u_k is held over period k, so against the period's mean state (x_k + x_{k+1})/2), with
    ω_r = √K_xx of the true plant. ``lock_time`` is the first time after which all three
    stay within ``LOCK_BANDS`` (NaN if they never do); the ``final_*`` are the last period's.
    """
    resonance = float(np.sqrt(cfg.plant.stiffness[0, 0]))
    span = max(int(round(2.0 * np.pi / resonance / cfg.dt)), 2)
    blocks = len(traj.time) // span
    x = traj.state[: blocks * span]
    ux = traj.control[: blocks * span, 0].reshape(blocks, span)
    phase = np.unwrap(np.arctan2(x[:, 0] * resonance, x[:, 2])).reshape(blocks, span)
    frequency = (phase[:, -1] - phase[:, 0]) / ((span - 1) * cfg.dt)
    ends = x[span - 1 :: span]
    amplitude = np.sqrt(ends[:, 0] ** 2 + (ends[:, 2] / resonance) ** 2)
    following = np.vstack([traj.state[1:], traj.final_state])[: blocks * span]
    pos = (0.5 * (x[:, 0] + following[:, 0])).reshape(blocks, span)
    vel = (0.5 * (x[:, 2] + following[:, 2])).reshape(blocks, span)
    force_phase = np.arctan2(resonance * np.sum(ux * pos, axis=1), np.sum(ux * vel, axis=1))
    time = traj.time[span - 1 :: span][:blocks]
    errors = (amplitude / cfg.drive.amplitude - 1.0, frequency / resonance - 1.0, force_phase)
    outside = np.zeros(blocks, dtype=bool)
    for e, band in zip(errors, LOCK_BANDS, strict=True):
        outside |= ~(np.abs(e) < band)
    lock = float("nan") if blocks == 0 or outside[-1] else float(time[np.flatnonzero(outside)[-1] + 1]
                                                                      if outside.any() else time[0])
    return {"lock_time": lock, "lock_bands": list(LOCK_BANDS), "resonance": resonance,
            "final_amplitude_error": float(errors[0][-1]) if blocks else float("nan"),
            "final_frequency_error": float(errors[1][-1]) if blocks else float("nan"),
            "final_phase_error_rad": float(errors[2][-1]) if blocks else float("nan"),
            "series": {"time": time, "amplitude": amplitude, "frequency": frequency, "force_phase": force_phase}}


def true_estimates(cfg: LoopConfig, time: float) -> Vector:
    """What a perfect estimator reports at ``time``: the plant's D, K, Ω_z(time) and the step then acting."""
    true = np.array(to_vector(cfg.plant), dtype=float)
    true[OMEGA_INDEX] = float(cfg.rate.at(np.array([time]))[0])
    if time >= cfg.disturbance.step_index(cfg.dt) * cfg.dt:
        true[7:] = cfg.disturbance.step_amplitude
    return true


def _relative(error: Vector, true: Vector) -> list[float]:
    """Error / |true|, NaN where the true value is 0 (d̄ without a step, a zero rate)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rel: list[float] = np.where(true != 0.0, error / np.abs(true), np.nan).tolist()
    return rel


def _estimate_metrics(traj: Trajectory, estimates: Matrix, cfg: LoopConfig) -> EstimateMetrics:
    """Final estimates against the truth, Ω̂ with its 1σ, the Cramér–Rao bound and Ω̂'s settling time."""
    final = estimates[-1]
    true = true_estimates(cfg, float(traj.time[-1]))
    omega0 = cfg.physical.omega0
    w = OMEGA_INDEX
    bound = cramer_rao(traj, cfg)
    sd = traj.final_stddev if traj.estimate_stddev is None else traj.estimate_stddev[-1]
    has_sd = sd is not None and sd[w] >= 0.0
    bound_w = None if bound.stddev is None else float(bound.stddev[w])
    band = max(OMEGA_SETTLING * abs(true[w]), 2.0 * (bound_w or 0.0))
    error = final - true
    sine = None
    if cfg.rate.kind == "sine" and cfg.rate.frequency > 0:
        half = len(traj.time) // 2  # past the start-up transient
        f_hz = cfg.rate.frequency * omega0 / (2 * np.pi)
        ratio, phase = sine_response(traj.time[half:] / omega0, cfg.rate.at(traj.time[half:]),
                                     estimates[half:, w], f_hz)
        sine = SineResponse(f_hz, ratio, phase)
    stddev = float(sd[w] * omega0) if has_sd and sd is not None else None
    return EstimateMetrics(
        rate_sine=sine,
        final_estimates=dict(zip(ESTIMATE_NAMES, final.tolist(), strict=True)),
        true_values=dict(zip(ESTIMATE_NAMES, true.tolist(), strict=True)),
        estimate_errors=dict(zip(ESTIMATE_NAMES, _relative(error, true), strict=True)),
        absolute_errors=dict(zip(ESTIMATE_NAMES, error.tolist(), strict=True)),
        final_stddev=None if sd is None else dict(zip(ESTIMATE_NAMES, sd.tolist(), strict=True)),
        bound=None if bound.stddev is None else dict(zip(ESTIMATE_NAMES, bound.stddev.tolist(), strict=True)),
        bound_note=bound.reason,
        omega_z=RateMetrics(
            estimate=float(final[w]), true=float(true[w]),
            estimate_rad_s=float(final[w] * omega0), estimate_deg_s=float(np.degrees(final[w] * omega0)),
            true_rad_s=float(true[w] * omega0),
            relative_error=_relative(error[w:w + 1], true[w:w + 1])[0],
            error_rad_s=float(error[w] * omega0),
            stddev_rad_s=stddev,
            bound_rad_s=None if bound_w is None else bound_w * omega0,
            settling_time=settling_time(traj.time, estimates[:, w] - true[w], band) if band > 0 else float("nan"),
            settling_band_rad_s=band * omega0),
        thermal=_thermal_metrics(cfg, len(traj.time) * cfg.dt, stddev))


def _thermal_metrics(cfg: LoopConfig, horizon: float, stddev_rad_s: float | None) -> ThermalMetrics | None:
    """The ARW limit, its 1σ after the run and the efficiency of the final 1σ (limit / 1σ).

    The 1σ after the run is N/√T; for the Kalman filter's Ω̂, of memory T_m, N/√(2·T_m).
    """
    limit = run_arw_limit(cfg)
    if limit is None:
        return None
    averaging = horizon
    if cfg.estimator_method == "kalman":  # Ω̂ of a memory T: an exponential window averages over 2T
        averaging = min(horizon, 2.0 * as_float(cfg.values["estimator.output_time"]))
    after = limit / np.sqrt(averaging / cfg.physical.omega0)
    return ThermalMetrics(cfg.thermal.temperature if cfg.thermal is not None else 0.0, limit,
                          limit * DEG_PER_ROOT_HOUR, after,
                          None if stddev_rad_s is None or stddev_rad_s <= 0.0 else after / stddev_rad_s,
                          [] if cfg.readout is not None else pickoff_limits(cfg), limit_name(cfg))


def format_omega(w: RateMetrics) -> str:
    """Ω̂ as ``9.97 ± 0.44 rad/s (1σ; bound 0.44)``, with the truth and the error."""
    sd, bound = w.stddev_rad_s, w.bound_rad_s
    text = f"{w.estimate_rad_s:.5g}"
    text += f" ± {sd:.2g} rad/s (1σ; " if sd is not None else " rad/s (no 1σ from this estimator; "
    text += f"bound {bound:.2g})" if bound is not None else "no bound)"
    rel = w.relative_error
    err = f"{100 * rel:+.3g} %" if np.isfinite(rel) else f"{w.error_rad_s:+.3g} rad/s"
    return f"{text}; true {w.true_rad_s:.5g} rad/s ({err})"


def format_summary(m: RunMetrics) -> str:
    """Return a plain-text table of ``summarize``'s output."""
    rows = [
        ("RMS e1 (whole run)", m.rms_e1),
        ("max |e1| (whole run)", m.max_e1),
        ("RMS e1 (last quarter)", m.rms_e1_last_quarter),
        ("max |e1| (last quarter)", m.max_e1_last_quarter),
        (f"settling time (|e1| < {m.settling_band:g})", m.settling_time),
        ("overshoot of e1", m.overshoot),
        ("peak |u|", m.peak_u),
    ]
    lines = [f"{'metric':34s} {'x':>12s} {'y':>12s}"]
    lines += [f"{name:34s} {v[0]:12.4g} {v[1]:12.4g}" for name, v in rows]
    e = m.estimates
    if e is None:
        return "\n".join(lines)
    lines.append("")
    lines.append(f"{'estimate (non-dimensional)':34s} {'final':>12s} {'true':>12s} {'error':>12s} "
                 f"{'1 sigma':>10s} {'CR bound':>10s}")
    sd, bound = e.final_stddev or {}, e.bound or {}
    for name, value in e.final_estimates.items():
        rel = e.estimate_errors[name]
        err = f"{100 * rel:11.3f}%" if np.isfinite(rel) else f"{e.absolute_errors[name]:12.4g}"
        s = sd.get(name, -1.0)
        lines.append(f"{name:34s} {value:12.6g} {e.true_values[name]:12.6g} {err} "
                     f"{f'{s:10.3g}' if s >= 0 else f'{chr(8212):>10s}'} "
                     f"{f'{bound[name]:10.3g}' if name in bound else f'{chr(8212):>10s}'}")
    lines.append("")
    w = e.omega_z
    lines.append(f"angular rate estimate: {format_omega(w)}")
    lines.append(f"Ω̂ settling time (within ±{w.settling_band_rad_s:.3g} rad/s for good): {w.settling_time:.4g}")
    if (th := e.thermal) is not None:
        eff = "" if th.efficiency is None else f"; the final 1σ is {w.stddev_rad_s:.3g} rad/s: " \
            f"efficiency {th.efficiency:.2f}"
        lines.append(f"{th.name}: {th.arw_limit_deg_sqrt_h:.3g} °/√h "
                     f"({th.arw_limit_rad_sqrt_s:.3g} rad/√s), 1σ ≥ {th.stddev_limit_rad_s:.3g} rad/s "
                     f"after this run{eff}")
        if th.pickoff_limits_deg_sqrt_h:
            lines.append(format_pickoff_limits(th.pickoff_limits_deg_sqrt_h))
    if (d := m.drive) is not None:
        bands = d.lock_bands
        lines.append(f"drive (PLL + AGC): locked at t = {d.lock_time:.4g} (|A/A_set − 1| < {bands[0]:g}, "
                     f"|ω/√K_xx − 1| < {bands[1]:g}, |phase| < {bands[2]:g} rad); at the end "
                     f"{d.final_amplitude_error:+.2g}, {d.final_frequency_error:+.2g}, "
                     f"{d.final_phase_error_rad:+.2g} rad")
    if (sine := e.rate_sine) is not None:
        lines.append(f"sine rate at {sine.frequency_hz:.4g} Hz (second half of the run): Ω̂ / Ω_z amplitude "
                     f"ratio {sine.amplitude_ratio:.4f}, phase {sine.phase_deg:+.1f}°")
    return "\n".join(lines)
