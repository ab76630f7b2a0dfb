"""The study's outputs: the members table (CSV), a markdown summary, figures, the worst members' re-runs."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from gyro_sim.core.parameters import NODE_GROUPS, Value
from gyro_sim.loop.batch import METRICS
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.montecarlo.run import Row, meets, success
from gyro_sim.montecarlo.spec import MonteCarloSpec

SUMMARY_METRICS = ("rms_e1_last_quarter_x", "rms_e1_last_quarter_y", "peak_u_x", "peak_u_y", "omega_error_rel",
                   "omega_settling_time", "k_error_max_rel", "d_error_max_rel")
PERCENTILES = (5, 50, 95)
WORST = 5
"""Members listed as the worst, by each of two rankings (tracking, Ω̂)."""


def parameter_names(spec: MonteCarloSpec) -> list[str]:
    """The table's parameter columns: fixed, grid, drawn."""
    return list(spec.fixed) + [n for a in spec.grid for n in a.parameters] + [d.name for d in spec.draw]


def _cell(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, list) else value


def write_table(rows: Sequence[Row], spec: MonteCarloSpec, path: Path) -> Path:
    """One CSV row per member: member, point, its parameters, ``METRICS``, success (0/1)."""
    columns = ["member", "point", *parameter_names(spec), "steps", *METRICS, "success"]
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            full = row | {"success": int(success(row, spec.criteria))}
            writer.writerow([_cell(full[c]) for c in columns])
    return path


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def point_summary(rows: Sequence[Row], spec: MonteCarloSpec) -> list[dict[str, Any]]:
    """Per grid point: members, success rate (95 % interval), divergences and percentiles of the key metrics."""
    out = []
    for point in range(len(spec.points)):
        mine = [r for r in rows if r["point"] == point]
        ok = sum(success(r, spec.criteria) for r in mine)
        stats: dict[str, tuple[float, ...]] = {}
        for name in SUMMARY_METRICS:
            values = np.array([abs(r[name]) if name == "omega_error_rel" else r[name] for r in mine], dtype=float)
            finite = values[np.isfinite(values)]
            stats[name] = tuple(float(np.percentile(finite, p)) for p in PERCENTILES) if finite.size else \
                (math.nan,) * len(PERCENTILES)
        passes = {metric: sum(meets(r, metric, b) for r in mine) for metric, b in spec.criteria.items()}
        out.append({"point": point, "label": spec.point_label(point), "members": len(mine), "success": ok,
                    "passes": passes,
                    "interval": wilson(ok, len(mine)), "diverged": int(sum(r["diverged"] > 0 for r in mine)),
                    "never_settled_omega": int(sum(not math.isfinite(r["omega_settling_time"]) for r in mine)),
                    "percentiles": stats})
    return out


def criteria_text(spec: MonteCarloSpec) -> str:
    """The success criteria in words."""
    words = {"max": "≤", "min": "≥", "abs_max": "|·| ≤"}
    return "; ".join(f"{m} {words[b]} {v:g}" for m, bounds in spec.criteria.items() for b, v in bounds.items())


def _fmt(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3g}"


def summary_markdown(summary: Sequence[dict[str, Any]], spec: MonteCarloSpec) -> str:
    """The per-point table as markdown."""
    head = ["grid point", "members", "success (95 % CI)", "diverged"]
    head += [f"meets {m}" for m in spec.criteria if m != "diverged"]
    head += [f"{n} p{'/p'.join(str(p) for p in PERCENTILES)}" for n in SUMMARY_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        if not s["members"]:  # a stopped study: nothing of this point ran
            lines.append("| " + " | ".join([s["label"], "0", "not run", *["—"] * (len(head) - 3)]) + " |")
            continue
        lo, hi = s["interval"]
        cells = [s["label"], str(s["members"]), f"{100 * s['success'] / max(s['members'], 1):.1f} % "
                 f"({100 * lo:.1f}–{100 * hi:.1f})", str(s["diverged"])]
        cells += [f"{100 * s['passes'][m] / max(s['members'], 1):.1f} %" for m in spec.criteria if m != "diverged"]
        cells += [" / ".join(_fmt(v) for v in s["percentiles"][n]) for n in SUMMARY_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def member_parameter_file(overrides: dict[str, Value], path: Path) -> Path:
    """Write a member's overrides as a ROS 2 parameter file: shared ones under ``/**``, the rest per node."""
    blocks: dict[str, dict[str, Any]] = {}
    node_of = {group: node for node, group in NODE_GROUPS.items()}
    for name, value in overrides.items():
        group = SCHEMA.specs[name].group
        node = "/**" if group == "shared" else node_of[group]
        params = blocks.setdefault(node, {"ros__parameters": {}})["ros__parameters"]
        *parents, leaf = name.split(".")
        for p in parents:
            params = params.setdefault(p, {})
        params[leaf] = value
    path.write_text(yaml.safe_dump(blocks, sort_keys=False), encoding="utf-8")
    return path


def worst_members(rows: Sequence[Row]) -> list[tuple[str, Row]]:
    """The ``WORST`` worst by tracking (diverged first) and by |Ω̂ error|, each with why it is listed."""
    def tracking(r: Row) -> float:
        rms = max(r["rms_e1_last_quarter_x"], r["rms_e1_last_quarter_y"])
        return math.inf if r["diverged"] or not math.isfinite(rms) else rms

    def omega(r: Row) -> float:
        e = abs(r["omega_error_rel"])
        return math.inf if r["diverged"] else (e if math.isfinite(e) else -1.0)

    picked: list[tuple[str, Row]] = []
    seen: set[int] = set()
    for why, key in (("tracking", tracking), ("Ω̂ error", omega)):
        for r in sorted(rows, key=key, reverse=True)[:WORST]:
            if r["member"] not in seen and key(r) >= 0:
                seen.add(r["member"])
                picked.append((why, r))
    return picked


def rerun_command(spec: MonteCarloSpec, member_file: Path, out: Path) -> str:
    """The one command that re-runs a member through the ROS graph into a bag."""
    files = " ".join(str(p) for p in (*spec.base, member_file))
    return f"gyro_run {files} --bag {out / 'bags' / member_file.stem}"


def plot_ecdf(rows: Sequence[Row], spec: MonteCarloSpec, path: Path) -> Path:
    """ECDF of the key metrics, one line per grid point."""
    import matplotlib.pyplot as plt

    panels: list[tuple[str, Callable[[Row], float], bool]] = [
              ("|Ω̂ − Ω_z| / Ω_z at the end", lambda r: abs(r["omega_error_rel"]), True),
              ("RMS e1, last quarter (max of x, y) [q0]",
               lambda r: max(r["rms_e1_last_quarter_x"], r["rms_e1_last_quarter_y"]), True),
              ("peak |u| (max of x, y)", lambda r: max(r["peak_u_x"], r["peak_u_y"]), True),
              ("Ω̂ settling time [1/ω0]", lambda r: r["omega_settling_time"], False),
              ("max |K̂ − K| / |K| at the end", lambda r: r["k_error_max_rel"], True),
              ("max |D̂ − D| / |D| at the end", lambda r: r["d_error_max_rel"], True)]
    # A fixed layout: constrained_layout measured every tick label's box, half of the figure's 1.2 s.
    fig, axes = plt.subplots(2, 3, figsize=(15, 9.5))
    fig.subplots_adjust(left=0.05, right=0.985, top=0.92, bottom=0.11, wspace=0.22, hspace=0.28)
    for ax, (title, value, log) in zip(axes.flat, panels, strict=True):
        spans: list[float] = []
        for point in range(len(spec.points)):
            v: NDArray[np.float64] = np.sort(np.array([value(r) for r in rows if r["point"] == point],
                                                      dtype=np.float64))
            n = len(v)
            v = v[np.isfinite(v)]
            if log:
                v = v[v > 0]
            if v.size == 0:
                continue
            ax.step(v, np.arange(1, v.size + 1) / n, where="post", label=spec.point_label(point))
            spans += [float(v[0]), float(v[-1])]
        if log and spans and max(spans) > 10 * min(spans):  # a log axis only where values span decades
            ax.set_xscale("log")
        else:
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))  # 8.5e-05, not 0.000085 overlapping
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("fraction of members")
        ax.set_ylim(0, 1.02)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if labels:
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 2), fontsize=9)
    fig.suptitle(f"Monte Carlo: {len(rows)} members, ECDF per grid point (a line short of 1: the rest is "
                 "NaN — never settled, not adaptive, or diverged)", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_omega_vs_parameters(rows: Sequence[Row], spec: MonteCarloSpec, path: Path) -> Path | None:
    """Final Ω̂ error against each drawn numeric parameter (None if nothing numeric is drawn)."""
    import matplotlib.pyplot as plt

    names = [d.name for d in spec.draw if d.kind != "choice" and not d.name.endswith(".seed")]
    if not names:
        return None
    cols = min(3, len(names))
    nrows = -(-len(names) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5 * cols, 3.6 * nrows + 0.8), squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.98, top=1 - 0.5 / (3.6 * nrows + 0.8), bottom=1.1 / (3.6 * nrows + 0.8),
                        wspace=0.3, hspace=0.45)
    for ax, name in zip(axes.flat, names, strict=False):
        for point in range(len(spec.points)):
            mine = [r for r in rows if r["point"] == point]
            ax.plot([r[name] for r in mine], [100 * r["omega_error_rel"] for r in mine], ".", ms=3, alpha=0.6,
                    label=spec.point_label(point))
        ax.set_xlabel(name)
        ax.set_yscale("symlog", linthresh=1.0)  # linear within ±1 %, logarithmic beyond: 1 % and 1e5 % both show
        ax.set_ylabel("Ω̂ error at the end [%]")
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 2), fontsize=9, markerscale=4)
    fig.suptitle("Final Ω̂ error against each drawn parameter", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(rows: Sequence[Row], spec: MonteCarloSpec, out: Path, engine: str, wall_time: float,
                 title: str = "Monte Carlo study") -> Path:
    """Write ``members.csv``, ``report.md``, the figures and the worst members' parameter files into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_table(rows, spec, out / "members.csv")
    summary = point_summary(rows, spec)
    plot_ecdf(rows, spec, out / "ecdf.png")
    scatter = plot_omega_vs_parameters(rows, spec, out / "omega_error_vs_parameters.png")
    ran = len(rows)
    planned = f"{spec.members} per grid point × {len(spec.points)} points"
    what = (f"{ran} members ({planned})" if ran == spec.size else
            f"**Stopped: {ran} of {spec.size} members ran** ({planned} planned; "
            f"{sum(1 for s in summary if not s['members'])} points not run); every figure below is of those {ran}")
    lines = [f"# {title}" + ("" if ran == spec.size else " (stopped)"), "",
             f"{what}, master seed {spec.seed}, {engine}, {wall_time:.1f} s wall ({_rate(rows, wall_time)}).", "",
             f"Success: {criteria_text(spec)}.", "",
             "Drawn: " + (", ".join(f"{d.name} ~ {d.kind}{list(d.args)}" for d in spec.draw) or "nothing") + ".",
             "", summary_markdown(summary, spec), "",
             "Percentiles over the members with a finite value; |Ω̂ error| is relative to Ω_z; times are "
             "non-dimensional (1/ω0).", "", "![ECDF](ecdf.png)", ""]
    if scatter is not None:
        lines += ["![Ω̂ error against the drawn parameters](omega_error_vs_parameters.png)", ""]
    lines += ["## Worst members", "", "Each re-runs through the ROS graph into a bag with the command shown.", ""]
    (out / "members").mkdir(exist_ok=True)
    for why, r in worst_members(rows):
        overrides = {n: r[n] for n in parameter_names(spec)}
        f = member_parameter_file(overrides, out / "members" / f"member_{int(r['member']):06d}.yaml")
        lines.append(f"- member {r['member']} ({spec.point_label(int(r['point']))}; worst by {why}): RMS e1 last "
                     f"quarter {_fmt(r['rms_e1_last_quarter_x'])}/{_fmt(r['rms_e1_last_quarter_y'])}, Ω̂ error "
                     f"{_fmt(100 * r['omega_error_rel'])} %, diverged {bool(r['diverged'])}  \n"
                     f"  `{rerun_command(spec, f, out)}`")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _rate(rows: Sequence[Row], wall_time: float) -> str:
    total = sum(int(r["steps"]) for r in rows)
    return f"{total / wall_time:,.0f} member-steps/s" if wall_time > 0 else "no time"
