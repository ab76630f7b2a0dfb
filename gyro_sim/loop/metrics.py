"""Metrics of one run: tracking error, control effort and the parameter estimates."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import ESTIMATE_NAMES, to_vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig

SETTLING_BAND = 0.02
"""|e1| band for the settling time: 2 % of the unit reference amplitude."""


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


def summarize(traj: Trajectory, cfg: LoopConfig) -> dict[str, Any]:
    """Return the run's metrics as a JSON-ready dict.

    Keys: ``rms_e1``, ``max_e1``, ``rms_e1_last_quarter``, ``max_e1_last_quarter``
    (per axis [x, y]), ``settling_time`` (per axis, band ``SETTLING_BAND``),
    ``peak_u`` (per axis), and for adaptive runs ``final_estimates``,
    ``true_values``, ``estimate_errors`` (relative), and ``omega_z`` in
    non-dimensional units, rad/s and deg/s.
    """
    e1 = tracking_error(traj, cfg)
    tail = e1[3 * len(e1) // 4 :]
    out: dict[str, Any] = {
        "steps": len(traj.time),
        "dt": cfg.dt,
        "rms_e1": _rms(e1),
        "max_e1": np.abs(e1).max(axis=0).tolist(),
        "rms_e1_last_quarter": _rms(tail),
        "max_e1_last_quarter": np.abs(tail).max(axis=0).tolist(),
        "settling_time": [settling_time(traj.time, e1[:, i]) for i in range(2)],
        "settling_band": SETTLING_BAND,
        "overshoot": [overshoot(e1[:, i]) for i in range(2)],
        "peak_u": np.abs(traj.control).max(axis=0).tolist(),
    }
    step_from = cfg.disturbance.step_index(cfg.dt)
    if any(cfg.disturbance.step_amplitude) and step_from < len(e1):
        after = e1[step_from:]
        out["after_step"] = {"time": cfg.disturbance.step_time, "rms_e1": _rms(after),
                             "max_e1": np.abs(after).max(axis=0).tolist()}
    if traj.estimates is not None:
        final = traj.estimates[-1]
        true = np.array(to_vector(cfg.plant), dtype=float)
        omega0 = cfg.physical.omega0
        out.update({
            "final_estimates": dict(zip(ESTIMATE_NAMES, final.tolist(), strict=True)),
            "true_values": dict(zip(ESTIMATE_NAMES, true.tolist(), strict=True)),
            "estimate_errors": dict(zip(ESTIMATE_NAMES, ((final - true) / np.abs(true)).tolist(), strict=True)),
            "omega_z": {
                "estimate": float(final[6]),
                "true": float(true[6]),
                "estimate_rad_s": float(final[6] * omega0),
                "estimate_deg_s": float(np.degrees(final[6] * omega0)),
                "true_rad_s": float(true[6] * omega0),
                "relative_error": float((final[6] - true[6]) / abs(true[6])),
            },
        })
    return out


def format_summary(m: dict[str, Any]) -> str:
    """Return a plain-text table of ``summarize``'s output."""
    rows = [
        ("RMS e1 (whole run)", m["rms_e1"]),
        ("max |e1| (whole run)", m["max_e1"]),
        ("RMS e1 (last quarter)", m["rms_e1_last_quarter"]),
        ("max |e1| (last quarter)", m["max_e1_last_quarter"]),
        (f"settling time (|e1| < {m['settling_band']:g})", m["settling_time"]),
        ("overshoot of e1", m["overshoot"]),
        ("peak |u|", m["peak_u"]),
    ]
    lines = [f"{'metric':34s} {'x':>12s} {'y':>12s}"]
    lines += [f"{name:34s} {v[0]:12.4g} {v[1]:12.4g}" for name, v in rows]
    if "final_estimates" in m:
        lines.append("")
        lines.append(f"{'estimate':34s} {'final':>12s} {'true':>12s} {'rel. error':>11s}")
        for name, value in m["final_estimates"].items():
            lines.append(f"{name:34s} {value:12.6g} {m['true_values'][name]:12.6g} "
                         f"{100 * m['estimate_errors'][name]:10.3f}%")
        w = m["omega_z"]
        lines.append("")
        lines.append(f"angular rate estimate: {w['estimate']:.6g} (non-dim) = {w['estimate_rad_s']:.5g} rad/s"
                     f" = {w['estimate_deg_s']:.5g} deg/s; true {w['true_rad_s']:.5g} rad/s"
                     f" ({100 * w['relative_error']:+.2f} %)")
    return "\n".join(lines)
