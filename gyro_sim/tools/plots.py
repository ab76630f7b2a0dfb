"""The study's and the analysis' figures: tracking errors, estimates, control (matplotlib)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gyro_sim.core.model import ESTIMATE_NAMES, OMEGA_INDEX, Vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import LOCK_BANDS, drive_startup, tracking_error, true_estimates

TIME_LABEL = "time t  [1/ω0 = 1 ms]"
LINE_STYLES = ({"lw": 1.6}, {"lw": 0.9, "ls": "--"})
"""A run and the one it is compared with: solid and wide, dashed and thin, so neither hides the other."""


def _style(ax: Axes, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def _zoom_after_transient(ax: Axes, series: list[Vector], true: float) -> None:
    """Limit y to the last three quarters of the run and the true value.

    So the convergence is visible; the clipped initial transient is noted on the axes.
    """
    tail = np.concatenate([s[len(s) // 4 :] for s in series] + [[true]])
    lo, hi = float(tail.min()), float(tail.max())
    pad = 0.15 * (hi - lo) or 0.05 * abs(true) or 1e-3
    full = np.concatenate(series)
    if full.min() < lo - pad or full.max() > hi + pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.text(0.01, 0.02, "initial transient clipped", transform=ax.transAxes, fontsize=7, color="0.4")


def _mark_step(axes: Sequence[Axes], cfg: LoopConfig) -> None:
    if any(cfg.disturbance.step_amplitude):
        for ax in axes:
            ax.axvline(cfg.disturbance.step_time, color="0.5", ls=":", lw=1.0)
        axes[0].text(cfg.disturbance.step_time, 1.0, f" step d = {list(cfg.disturbance.step_amplitude)}",
                     transform=axes[0].get_xaxis_transform(), va="bottom", fontsize=8, color="0.3")


def plot_tracking(traj: Trajectory, cfg: LoopConfig, title: str = "Tracking errors",
                  compare: Trajectory | None = None, labels: tuple[str, str] = ("", "")) -> Figure:
    """Figure like the paper's Figs 3, 4, 7, 8, 9: e1 per axis, linear and |e1| on a log scale.

    ``compare`` (same reference) is drawn dashed in grey, named by ``labels[1]``.
    """
    import matplotlib.pyplot as plt

    e1 = tracking_error(traj, cfg)
    other = tracking_error(compare, cfg) if compare is not None else None
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True, constrained_layout=True)
    for i, axis in enumerate("xy"):
        axes[i].plot(traj.time, e1[:, i], lw=0.8, color=f"C{i}", label=labels[0] or None)
        if compare is not None and other is not None:
            axes[i].plot(compare.time, other[:, i], lw=0.8, ls="--", color="0.4", label=labels[1])
            axes[i].legend(loc="upper right", fontsize=8)
        _style(axes[i], f"e1,{axis} = {axis} − {axis}_d  [q0 = 1 µm]")
    for i, axis in enumerate("xy"):
        axes[2].semilogy(traj.time, np.maximum(np.abs(e1[:, i]), 1e-12), lw=0.6, color=f"C{i}", label=f"|e1,{axis}|")
    axes[2].legend(loc="upper right")
    _style(axes[2], "|e1|  [q0], log scale")
    axes[-1].set_xlabel(TIME_LABEL)
    _mark_step(axes, cfg)
    fig.suptitle(title)
    return fig


def plot_estimates(traj: Trajectory, cfg: LoopConfig, title: str = "Parameter estimates",
                   compare: Trajectory | None = None, labels: tuple[str, str] = ("estimate", "other")) -> Figure:
    """Figure like the paper's Figs 5 and 10: D̂, K̂, d̂ and Ω̂_z, true values dashed.

    Ω̂_z gets the bottom row: zoomed on its convergence with the ±1σ band of estimators that
    give one, and beside it |Ω̂_z − Ω_z| on a log scale over the whole run (the transient).
    """
    import matplotlib.pyplot as plt

    if traj.estimates is None:
        raise ValueError("the run has no estimates (a law without adaptation)")
    estimates = traj.estimates
    runs = [(traj, labels[0])] + ([(compare, labels[1])] if compare is not None and compare.estimates is not None
                                  else [])
    true = true_estimates(cfg, float(traj.time[-1]))
    k_step = cfg.disturbance.step_index(cfg.dt)
    fig = plt.figure(figsize=(13, 8.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 4)
    panels = {name: fig.add_subplot(grid[row, col]) for row, names in enumerate(
        (("D_xx", "D_xy", "D_yy", "d_x"), ("K_xx", "K_xy", "K_yy", "d_y"))) for col, name in enumerate(names)}
    omega_ax, log_ax = fig.add_subplot(grid[2, :3]), fig.add_subplot(grid[2, 3])
    omega0 = cfg.physical.omega0
    for i, name in enumerate(ESTIMATE_NAMES):
        if name == "Omega_z":
            continue
        ax = panels[name]
        series = []
        for n, (run, label) in enumerate(runs):
            assert run.estimates is not None
            series.append(run.estimates[:, i])
            ax.plot(run.time, series[-1], label=label, **LINE_STYLES[n])
        truth = np.where(traj.time >= k_step * cfg.dt, true[i], 0.0) if name.startswith("d_") else true[i]
        ax.plot(traj.time, np.broadcast_to(truth, traj.time.shape), color="k", ls="--", lw=1.0, label="true (plant)")
        _zoom_after_transient(ax, series, float(true[i]))
        _style(ax, f"{name[0]}̂_{name[2:]}  [non-dim]")
    w = OMEGA_INDEX
    truth_of = {id(r): cfg.rate.at(r.time) * omega0 for r, _ in runs}  # Ω_z(t) [rad/s]: it may vary
    for n, (run, label) in enumerate(runs):
        assert run.estimates is not None
        rate = run.estimates[:, w] * omega0
        omega_ax.plot(run.time, rate, color=f"C{n}", label=label, zorder=3 - 2 * n, alpha=1.0 - 0.5 * n,
                      **LINE_STYLES[n])
        log_ax.semilogy(run.time, np.maximum(np.abs(rate - truth_of[id(run)]), 1e-9), lw=0.7, color=f"C{n}")
        sd = run.estimate_stddev
        if sd is not None and (sd[:, w] >= 0).all():
            band = sd[:, w] * omega0
            omega_ax.fill_between(run.time, rate - band, rate + band, color=f"C{n}", alpha=0.3, lw=0, zorder=2,
                                  label=f"{label} ± 1σ")
    truth = truth_of[id(traj)]
    omega_ax.plot(traj.time, truth, color="k", ls="--", lw=1.0, label="true Ω_z")
    # The range of the first run's second half and of the truth (the comparison may leave it), and
    # never less than ±1 % of the rate, so the true rate and the estimate's band are readable.
    half = len(traj.time) // 2
    tail = np.concatenate([estimates[half:, w] * omega0, truth[half:]])
    mid = 0.5 * (float(tail.max()) + float(tail.min()))
    span = max(0.5 * float(tail.max() - tail.min()), 0.01 * abs(float(np.mean(truth))), 1e-3)
    omega_ax.set_ylim(mid - 1.3 * span, mid + 1.3 * span)
    omega_ax.text(0.01, 0.02, f"zoomed on {labels[0]!r}'s second half; the whole run, all lines: right",
                  transform=omega_ax.transAxes, fontsize=7, color="0.4")
    _style(omega_ax, "Ω̂_z  [rad/s]")
    _style(log_ax, "|Ω̂_z − Ω_z|  [rad/s]")
    omega_ax.legend(loc="upper right", fontsize=8)
    panels["D_xx"].legend(loc="best", fontsize=7)
    for ax in (omega_ax, log_ax):
        ax.set_xlabel(TIME_LABEL)
    _mark_step([omega_ax, log_ax, panels["d_x"], panels["d_y"]], cfg)
    fig.suptitle(title)
    return fig


def plot_control(traj: Trajectory, title: str = "Control forces") -> Figure:
    """Figure like the paper's Figs 6 and 11: u_x and u_y.

    The axes show the steady state (the range of the last three quarters); an inset shows the
    start, whose peak would otherwise squash it.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    start = traj.time < min(1.0, float(traj.time[-1]) / 4)
    for i, axis in enumerate("xy"):
        u = traj.control[:, i]
        axes[i].plot(traj.time, u, lw=0.6, color=f"C{i}")
        peak = np.abs(u).max()
        _style(axes[i], f"u_{axis}  [non-dim force]")
        axes[i].set_title(f"peak |u_{axis}| = {peak:.4g} (at the start, inset)", fontsize=9, loc="right")
        _zoom_after_transient(axes[i], [u], float(np.median(u[len(u) // 4:])))
        if start.any():
            inset = axes[i].inset_axes((0.72, 0.58, 0.26, 0.38))
            inset.plot(traj.time[start], u[start], lw=0.6, color=f"C{i}")
            inset.tick_params(labelsize=6)
            inset.set_title("start", fontsize=7)
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(title)
    return fig


def plot_drive(traj: Trajectory, cfg: LoopConfig, title: str = "Drive start-up (PLL + AGC)") -> Figure:
    """Law ftr: the drive's amplitude, frequency and force phase per drive period, and the lock time."""
    import matplotlib.pyplot as plt

    d = drive_startup(traj, cfg)
    s = d["series"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, constrained_layout=True)
    amp_err = s["amplitude"] / cfg.drive.amplitude - 1.0
    freq_err = s["frequency"] / d["resonance"] - 1.0
    for ax, values, band, label in ((axes[0], amp_err, LOCK_BANDS[0], "Â / A_set − 1"),
                                    (axes[1], freq_err, LOCK_BANDS[1], "ω / √K_xx − 1"),
                                    (axes[2], s["force_phase"], LOCK_BANDS[2], "phase of u_x vs ẋ  [rad]")):
        ax.plot(s["time"], values, lw=0.8)
        ax.set_yscale("symlog", linthresh=band / 10)
        ax.axhspan(-band, band, color="0.85", zorder=0)
        _style(ax, label)
        if np.isfinite(d["lock_time"]):
            ax.axvline(d["lock_time"], color="C3", ls="--", lw=0.8)
    nominal = float(np.sqrt(cfg.nominal.stiffness[0, 0])) / d["resonance"] - 1.0
    axes[1].axhline(nominal, color="0.4", ls=":", lw=0.8)
    axes[1].set_title(f"dotted: the PLL's start, the nominal resonance ({nominal:+.2%})", fontsize=9, loc="right")
    axes[0].set_title(f"locked at t = {d['lock_time']:.4g} (dashed; grey: the lock bands)", fontsize=9, loc="right")
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(title)
    return fig
