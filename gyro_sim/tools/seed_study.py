"""The study's claims on many seeds: each estimator × scenario × seed, through the pure loop.

The pure loop is the reference the graph equals bit for bit (tested), so a seed study
through it gives the graph's numbers at ~10× its speed; runs are spread over the cores.
For the step scenarios the seeds draw the paper's randn on top of the step (without noise
the Cramér–Rao bound is 0 and a seed changes nothing).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gyro_sim.core.model import ESTIMATE_NAMES, OMEGA_INDEX
from gyro_sim.core.parameters import Value, as_float
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import summarize
from gyro_sim.loop.simulate import simulate
from gyro_sim.tools.claims import with_values


@dataclass(frozen=True)
class SeedScenario:
    """A study scenario run on many seeds: ``config/scenarios/<name>.yaml`` + ``overrides``."""

    name: str
    label: str
    overrides: dict[str, Value] = field(default_factory=dict)


NOISE = {"disturbance.noise_std": 1.0, "disturbance.sample_time": 0.001}
SEED_SCENARIOS = (
    SeedScenario("fig04_abc_noise", "noise (randn, std 1 per period)"),
    SeedScenario("fig07_step", "step of {step} at t = {step_time} + noise, ρ = {rho}", dict(NOISE)),
    SeedScenario("fig08_step_robust", "step of {step} at t = {step_time} + noise, ρ = {rho}", dict(NOISE)),
)
ESTIMATORS: dict[str, dict[str, Value]] = {
    "gradient": {},
    "least_squares": {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0]},
}
"""Estimator → its overrides. Least squares runs with the ABC with an adapted correction it ships with."""
SEEDS = range(101, 121)
"""20 seeds, none of which was used to choose any setting (tuning used seeds 1–5)."""


def run_member(member: tuple[Path, str, str, int, float | None]) -> dict[str, Any]:
    """One run: (config dir, scenario, estimator, seed, horizon) → its metrics row."""
    configs, scenario, estimator, seed, horizon = member
    sc = next(s for s in SEED_SCENARIOS if s.name == scenario)
    overrides: dict[str, Value] = {**sc.overrides, **ESTIMATORS[estimator], "disturbance.seed": seed}
    if horizon is not None:
        overrides["horizon"] = horizon
    cfg = LoopConfig.from_files(configs / "abc.yaml", configs / "scenarios" / f"{scenario}.yaml", overrides=overrides)
    traj = simulate(cfg)
    m = summarize(traj, cfg)
    estimates = m.require_estimates()  # every seed-study estimator is adaptive
    w = estimates.omega_z
    rel = {n: estimates.estimate_errors[n] for n in ESTIMATE_NAMES[:OMEGA_INDEX]}
    return {
        "scenario": scenario, "estimator": estimator, "seed": seed,
        "omega_error_rad_s": w.error_rad_s, "omega_stddev_rad_s": w.stddev_rad_s,
        "omega_bound_rad_s": w.bound_rad_s, "omega_true_rad_s": w.true_rad_s,
        "rho": as_float(cfg.values["robust.rho"]), "step_time": cfg.disturbance.step_time,
        "step": max(abs(a) for a in cfg.disturbance.step_amplitude),
        "omega_settling_time": w.settling_time,
        "k_error": max(abs(rel[n]) for n in ("K_xx", "K_xy", "K_yy")),
        "d_error": max(abs(rel[n]) for n in ("D_xx", "D_xy", "D_yy")),
        "rms_e1_last_quarter": max(m.rms_e1_last_quarter),
        "diverged": not bool(np.isfinite(traj.state).all()),
    }


def seed_study(configs: Path, seeds: Sequence[int] = SEEDS, horizon: float | None = None,
               processes: int | None = None, progress: Callable[[int, int], None] | None = None,
               ) -> list[dict[str, Any]]:
    """Every scenario × estimator × seed; rows in a fixed order whatever the process count."""
    members = [(configs, sc.name, est, seed, horizon) for sc in SEED_SCENARIOS for est in ESTIMATORS for seed in seeds]
    rows: list[dict[str, Any]] = []
    with multiprocessing.get_context("spawn").Pool(processes or os.cpu_count() or 1) as pool:
        for row in pool.imap(run_member, members):
            rows.append(row)
            if progress is not None:
                progress(len(rows), len(members))
    return rows


def summarize_seeds(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per scenario × estimator: mean and std of the final Ω̂ error, the bound, coverage, K̂, D̂, RMS e1."""
    out = []
    for sc in SEED_SCENARIOS:
        for est in ESTIMATORS:
            group = [r for r in rows if r["scenario"] == sc.name and r["estimator"] == est]
            if not group:
                continue
            err = np.array([r["omega_error_rad_s"] for r in group])
            bound = float(np.mean([r["omega_bound_rad_s"] or 0.0 for r in group]))
            sds = [r["omega_stddev_rad_s"] for r in group]
            covered = (sum(abs(e) <= 2 * s for e, s in zip(err, sds, strict=True)) if all(s is not None for s in sds)
                       else None)
            rms = float(np.sqrt(np.mean(err**2)))
            out.append({
                "scenario": sc.name, "estimator": est,
                "label": with_values(sc.label, group[0]["step"], group[0]["step_time"], group[0]["rho"]),
                "seeds": len(group),
                "omega_true_rad_s": group[0]["omega_true_rad_s"], "rho": group[0]["rho"],
                "step_time": group[0]["step_time"],
                "omega_error_mean_rad_s": float(err.mean()), "omega_error_std_rad_s": float(err.std(ddof=1))
                if len(err) > 1 else 0.0,
                "omega_error_rms_rad_s": rms, "bound_rad_s": bound, "rms_over_bound": rms / bound if bound else None,
                "covered_2sigma": covered,
                "k_error_max": max(r["k_error"] for r in group), "d_error_max": max(r["d_error"] for r in group),
                "rms_e1_last_quarter_mean": float(np.mean([r["rms_e1_last_quarter"] for r in group])),
                "omega_settling_time_median": float(np.nanmedian([r["omega_settling_time"] for r in group]))
                if any(np.isfinite(r["omega_settling_time"]) for r in group) else float("nan"),
                "diverged": sum(r["diverged"] for r in group),
            })
    return out


def seeds_table(summary: list[dict[str, Any]]) -> list[str]:
    """The markdown table of ``summarize_seeds``."""
    lines = ["| scenario | estimator | final Ω̂ error, mean ± std [rad/s] | RMS error | CR bound (1σ) | RMS / bound "
             "| true Ω_z within ±2σ | K̂ max error | D̂ max error | RMS e1 last quarter | Ω̂ settling (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        ratio = f"{s['rms_over_bound']:.2f}" if s["rms_over_bound"] is not None else "—"
        cover = f"{s['covered_2sigma']} of {s['seeds']}" if s["covered_2sigma"] is not None else "no 1σ"
        lines.append(
            f"| {s['label']} | {s['estimator']} "
            f"| {s['omega_error_mean_rad_s']:+.3g} ± {s['omega_error_std_rad_s']:.3g} "
            f"| {s['omega_error_rms_rad_s']:.3g} | {s['bound_rad_s']:.3g} | {ratio} | {cover} "
            f"| {100 * s['k_error_max']:.3g} % | {100 * s['d_error_max']:.3g} % "
            f"| {s['rms_e1_last_quarter_mean']:.3g} | {s['omega_settling_time_median']:.3g} |")
    return lines
