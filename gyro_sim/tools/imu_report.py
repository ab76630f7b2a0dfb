"""The report of a bag of a gyro's 'imu' stream alone (``gyro_analyze`` on gyro_node's or gyro_characterize's).

Per sensed axis (``ImuRecord.axes``): the mean rate, its scatter and the stated 1σ, and the
Allan deviation by the one ARW procedure (``output_allan``: the start-up left out) beside the loop's ARW limit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gyro_sim.bag.imu import AXES, ImuRecord
from gyro_sim.core.parameters import as_float
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import run_arw_limit
from gyro_sim.tools.figures_of_merit import (
    WHITE_FROM_MEMORIES,
    AllanResult,
    allan_start_s,
    allan_start_samples,
    output_allan,
)


def imu_report(record: ImuRecord, figure: Path | None = None) -> tuple[str, dict[str, Any]]:
    """The report of an 'imu' stream: text and the dict of ``metrics.json``; with ``figure``, its Allan plot."""
    cfg, rate_hz = record.cfg, record.sample_rate_hz
    seconds = float(record.stamps_ns[-1] - record.stamps_ns[0]) * 1e-9
    limit = run_arw_limit(cfg)
    lines = [f"'imu': {len(record.stamps_ns)} messages over {seconds:.6g} s ({rate_hz:.6g} Hz); law "
             f"'{cfg.law.name}', estimator '{cfg.estimator_method}'; axes {list(record.axes)}"]
    out: dict[str, Any] = {"messages": len(record.stamps_ns), "seconds": seconds, "rate_hz": rate_hz,
                           "law": cfg.law.name, "estimator": cfg.estimator_method, "axes": {}}
    start_s = allan_start_s(cfg)
    memory_s = as_float(cfg.values["estimator.output_time"]) / cfg.physical.omega0
    enough = seconds - start_s >= 20.0 * WHITE_FROM_MEMORIES * memory_s
    first = min(allan_start_samples(cfg, rate_hz), len(record.stamps_ns) - 1)  # the start-up left out of all
    lines.append(f"from t = {first / rate_hz:.3g} s on (the start-up left out: {start_s:g} s)")
    out["from_s"] = first / rate_hz
    lines.append(f"{'axis':4s} {'mean [rad/s]':>14s} {'scatter 1σ':>11s} {'stated 1σ':>10s} {'ARW [°/√h]':>22s} "
                 f"{'bias inst. [°/h]':>17s}")
    allans: dict[str, AllanResult] = {}
    for axis in record.axes:
        i = AXES.index(axis)
        stated = float(np.sqrt(np.median(record.variances[i, first:])))
        rate = record.rates[i, first:]
        allan: AllanResult | None = output_allan(record.rates[i], rate_hz, cfg) if enough else None
        if allan is not None:
            allans[axis] = allan
        arw = (f"{allan.arw_deg_sqrt_h:.3g} ({allan.arw_interval_deg_sqrt_h[0]:.3g}–"
               f"{allan.arw_interval_deg_sqrt_h[1]:.3g})" if allan is not None else "—")
        bias = ((f"{allan.bias_instability_deg_h:.3g}" if allan.flicker else f"< {allan.bias_instability_deg_h:.3g}")
                if allan is not None else "—")
        lines.append(f"{axis:4s} {float(rate.mean()):14.6g} {float(rate.std()):11.3g} {stated:10.3g} {arw:>22s} "
                     f"{bias:>17s}")
        out["axes"][axis] = {"mean_rad_s": float(rate.mean()), "scatter_rad_s": float(rate.std()),
                             "stated_stddev_rad_s": stated,
                             "arw_deg_sqrt_h": allan.arw_deg_sqrt_h if allan is not None else None,
                             "bias_instability_deg_h": allan.bias_instability_deg_h if allan is not None else None,
                             "bias_instability_is_upper_bound": (not allan.flicker) if allan is not None else None}
    if not enough:
        lines.append(f"(the Allan deviation needs >= {start_s + 20 * WHITE_FROM_MEMORIES * memory_s:g} s of "
                     f"'imu': the start-up {start_s:g} s and 20 × {WHITE_FROM_MEMORIES} output memories)")
    if limit is not None:
        lines.append(f"ARW limit of this loop: {limit * DEG_PER_ROOT_HOUR:.3g} °/√h")
        out["arw_limit_deg_sqrt_h"] = limit * DEG_PER_ROOT_HOUR
    if figure is not None and allans:
        plot_allan(allans, None if limit is None else limit * DEG_PER_ROOT_HOUR, figure)
    return "\n".join(lines), out


def plot_allan(allans: dict[str, AllanResult], limit_deg_sqrt_h: float | None, path: Path) -> None:
    """Each axis's Allan deviation [°/h] against τ, with the loop's ARW limit."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    taus = np.array([])
    for n, (axis, a) in enumerate(allans.items()):
        taus = np.asarray(a.taus_s)
        ax.loglog(taus, np.asarray(a.adev_rad_s) * 180 / np.pi * 3600, "o-", ms=3, color=f"C{n}",
                  label=f"{axis}: ARW {a.arw_deg_sqrt_h:.3g} °/√h")
    if limit_deg_sqrt_h is not None and taus.size:
        ax.loglog(taus, limit_deg_sqrt_h * 60.0 / np.sqrt(taus), "--", color="0.3", lw=1,
                  label=f"ARW limit {limit_deg_sqrt_h:.3g} °/√h")
    ax.set_xlabel("averaging time τ [s]")
    ax.set_ylabel("Allan deviation of 'imu'  [°/h]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Allan deviation of the 'imu' stream (the start-up left out)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
