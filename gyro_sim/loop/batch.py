"""The closed loop for N members at once: the Monte Carlo core.

Members of one batch share the control grid, the law, the estimator method and the
reference (``batch_key``); everything else — the true plant, the rate profile, the
disturbance and its seed, the gains, the initial state and estimates — is each member's
own. Every member runs the single loop's compiled kernels (``gyro_sim.loop.members``), so
its trajectory equals its single run bit for bit (``test/test_batch.py``). Trajectories are
reduced to metrics while they run: memory is O(N × chunk), not O(N × steps).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import to_vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members, batch_key
from gyro_sim.loop.metrics import OMEGA_SETTLING, SETTLING_BAND

__all__ = ["METRICS", "BatchResult", "batch_key", "simulate_batch"]

METRICS: dict[str, str] = {
    "rms_e1_x": "RMS of e1_x over the whole run (units of q0)",
    "rms_e1_y": "RMS of e1_y over the whole run",
    "rms_e1_last_quarter_x": "RMS of e1_x over the last quarter",
    "rms_e1_last_quarter_y": "RMS of e1_y over the last quarter",
    "max_e1_x": "max |e1_x| over the whole run",
    "max_e1_y": "max |e1_y| over the whole run",
    "settling_time_x": f"first time after which |e1_x| < {SETTLING_BAND:g} (non-dim.; NaN: never)",
    "settling_time_y": f"first time after which |e1_y| < {SETTLING_BAND:g}",
    "peak_u_x": "max |u_x| (non-dimensional force)",
    "peak_u_y": "max |u_y|",
    "omega_estimate_rad_s": "final Omega^_z [rad/s]",
    "omega_error_rad_s": "final Omega^_z - Omega_z [rad/s]",
    "omega_error_rel": "final (Omega^_z - Omega_z)/|Omega_z|",
    "omega_settling_time": f"first time after which |Omega^_z - Omega_z(t)| < {OMEGA_SETTLING:g} |Omega_z| "
                           "(NaN: never)",
    "k_error_max_rel": "largest |K^ - K|/|K| over K_xx, K_xy, K_yy at the end (those not 0)",
    "d_error_max_rel": "largest |D^ - D|/|D| over D_xx, D_xy, D_yy at the end",
    "diverged": "1 if the state left safety.max_state or an estimate safety.max_estimate, or either became "
                "non-finite (where the graph's plant or estimator node stops)",
    "diverged_at": "time of that (non-dimensional; NaN if it did not)",
}
"""Per-member metrics, name → meaning; adaptive-only ones are NaN for the dull law."""


@dataclass(frozen=True)
class BatchResult:
    """What ``simulate_batch`` returns.

    Attributes:
        metrics: ``METRICS`` name → one value per member.
        trajectories: Each member's trajectory, if recorded (``record=True``), else None.
    """

    metrics: dict[str, NDArray[np.float64]]
    trajectories: list[Trajectory] | None


def simulate_batch(cfgs: Sequence[LoopConfig], record: bool = False,
                   progress: Callable[[int], None] | None = None) -> BatchResult:
    """Run the closed loops of ``cfgs`` (one ``batch_key``) side by side.

    Args:
        cfgs: The members' configurations.
        record: Keep every member's trajectory (memory N × steps; for tests and re-runs).
        progress: Called with the number of steps done after each chunk.

    Returns:
        Per-member metrics (and trajectories if asked).

    Raises:
        ValueError: if the members do not share a ``batch_key``.
    """
    members = Members(cfgs)
    members.run(record=record, on_chunk=None if progress is None else (lambda k, _: progress(k)))
    return BatchResult(summarize_members(members), members.trajectories() if record else None)


def summarize_members(members: Members) -> dict[str, NDArray[np.float64]]:
    """The ``METRICS`` of members that ran to the end of their horizon."""
    metrics = _running_metrics(members)
    true = np.array([to_vector(c.plant) for c in members.cfgs])
    metrics.update(_estimate_errors(members.final_theta, true, members.final_rate, members.cfgs[0].physical.omega0,
                                    members.adaptive, metrics["diverged"] > 0))
    return metrics


def _running_metrics(m: Members) -> dict[str, NDArray[np.float64]]:
    """The metrics of ``METRICS`` that come from the running sums (the estimate errors are ``_estimate_errors``)."""
    n, tail = m.steps, m.steps - 3 * m.steps // 4

    def settling(last_outside: NDArray[np.float64]) -> NDArray[np.float64]:
        """First time after the last step outside the band: 0 if never outside, NaN if outside at the end."""
        return np.where(last_outside == n - 1, np.nan, (last_outside + 1.0) * m.dt)

    diverged = m.metric("diverged_at") >= 0
    out = {"diverged": diverged.astype(np.float64),
           "diverged_at": np.where(diverged, m.metric("diverged_at") * m.dt, np.nan),
           "omega_settling_time": settling(m.metric("omega_outside"))}
    for axis in "xy":
        out[f"rms_e1_{axis}"] = np.sqrt(m.metric(f"sum_e1_{axis}") / n)
        out[f"rms_e1_last_quarter_{axis}"] = np.sqrt(m.metric(f"tail_sum_e1_{axis}") / tail)
        out[f"max_e1_{axis}"] = m.metric(f"max_e1_{axis}").copy()
        out[f"settling_time_{axis}"] = settling(m.metric(f"outside_{axis}"))
        out[f"peak_u_{axis}"] = m.metric(f"peak_u_{axis}").copy()
    for name, value in out.items():  # a diverged member's sums mean nothing
        if name not in ("diverged", "diverged_at"):
            value[diverged] = np.nan
    return out


def _estimate_errors(theta: NDArray[np.float64], true: NDArray[np.float64], omega: NDArray[np.float64],
                     omega0: float, adaptive: bool, diverged: NDArray[np.bool_]) -> dict[str, NDArray[np.float64]]:
    """Final Ω̂, K̂, D̂ (θ of the last step, (N, 9)) against the truth (NaN for the dull law and diverged members)."""
    members = len(true)
    if not adaptive:
        nan = np.full(members, np.nan)
        return {name: nan.copy() for name in ("omega_estimate_rad_s", "omega_error_rad_s", "omega_error_rel",
                                              "k_error_max_rel", "d_error_max_rel")}
    omega_hat = theta[:, 6].copy()
    with np.errstate(divide="ignore", invalid="ignore"):  # a true 0 (a trimmed K_xy, a zero rate) has no relative error
        rel = np.where(true[:, :6] != 0.0, np.abs(theta[:, :6] - true[:, :6]) / np.abs(true[:, :6]), np.nan)
        omega_rel = np.where(omega != 0.0, (omega_hat - omega) / np.abs(omega), np.nan)
    out = {"omega_estimate_rad_s": omega_hat * omega0, "omega_error_rad_s": (omega_hat - omega) * omega0,
           "omega_error_rel": omega_rel, "k_error_max_rel": np.fmax.reduce(rel[:, 3:], axis=1),
           "d_error_max_rel": np.fmax.reduce(rel[:, :3], axis=1)}
    for value in out.values():
        value[diverged] = np.nan
    return out
