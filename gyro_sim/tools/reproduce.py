"""gyro_reproduce: the paper's simulation study (section 5) through the node graph.

Each scenario is config/abc.yaml with an overlay from config/scenarios/. Every
scenario runs through the ROS graph in one process, is recorded to a bag, and is
analysed from that bag; the study writes fig03.png … fig11.png in the paper's
arrangement and report.md with the metrics and the paper's claims checked.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from gyro_sim.bag.reader import BagError, RecordedRun, load_run
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import ParameterError, as_float
from gyro_sim.core.yaml_text import load_yaml
from gyro_sim.graph import GraphError, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import EstimateMetrics, RateMetrics, RunMetrics, format_omega, summarize
from gyro_sim.montecarlo.report import criteria_text, point_summary, summary_markdown, wilson
from gyro_sim.montecarlo.report import write_report as write_mc_report
from gyro_sim.montecarlo.run import Engine, Row, default_workers, meets, run_study
from gyro_sim.montecarlo.spec import MonteCarloSpec, parse_spec
from gyro_sim.tools.characterize import datasheet_table
from gyro_sim.tools.claims import Claim, Criterion, with_run_values
from gyro_sim.tools.cli import default_config, error, interruptible, json_text
from gyro_sim.tools.plots import plot_control, plot_estimates, plot_tracking
from gyro_sim.tools.seed_study import ESTIMATORS, SEEDS, seed_study, seeds_table, summarize_seeds

PAPER_HORIZON = 40.0
"""The paper's run length; a shorter study cannot refute its claims."""
MEMBERS = 500
"""Members per case of the robustness study in ``make run``."""
LOOP_MEMBERS = 100
"""Devices per loop in ``make run``'s comparison of the loops (~45 s on one core)."""


@dataclass(frozen=True)
class Scenario:
    """One run of the study: ``config/scenarios/<name>.yaml`` over ``config/abc.yaml``."""

    name: str
    label: str


SCENARIOS = (
    Scenario("fig03_dull", "dull controller (nominal D0, K0, Ω0, no adaptation)"),
    Scenario("fig04_abc", "ABC, no disturbance"),
    Scenario("fig04_abc_noise", "ABC, random disturbance d = randn"),
    Scenario("fig07_step", "ABC, step of {step} at t = {step_time}, no robust term (ρ = {rho})"),
    Scenario("fig08_step_robust", "ABC, step of {step} at t = {step_time}, robust term ρ = {rho}"),
    Scenario("fig09_park", "Park's adaptive controller, random disturbance"),
    Scenario("ls_noise", "least squares + ABC with an adapted correction, d = randn"),
    Scenario("ls_step_robust", "least squares + ABC with an adapted correction, step of {step} at t = {step_time}, "
                               "ρ = {rho}"),
)


def config_dir() -> Path:
    """The installed config directory (see ``gyro_sim.tools.cli.default_config``)."""
    return default_config().parent


def run_scenarios(out: Path, configs: Path, horizon: float | None = None,
                  names: list[str] | None = None) -> dict[str, RecordedRun]:
    """Run, record and read back each scenario; print progress per scenario."""
    runs: dict[str, RecordedRun] = {}
    overrides = {} if horizon is None else {"horizon": horizon}
    chosen = [s for s in SCENARIOS if names is None or s.name in names]
    for i, sc in enumerate(chosen, 1):
        bag = out / "bags" / sc.name
        if bag.exists():
            shutil.rmtree(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)

        def progress(done: int, steps: int, rate: float, sc: Scenario = sc) -> None:
            print(f"    {sc.name}: step {done:>6d}/{steps}  {rate:7.0f} steps/s", file=sys.stderr, flush=True)

        print(f"[{i}/{len(chosen)}] {sc.name}", file=sys.stderr, flush=True)
        result = run_graph([configs / "abc.yaml", configs / "scenarios" / f"{sc.name}.yaml"],
                           overrides=overrides, bag=bag, progress=progress)
        runs[sc.name] = load_run(bag)
        print(f"    {sc.name}: {with_run_values(sc.label, runs[sc.name].cfg)}: {len(result.trajectory.time)} steps "
              f"in {result.wall_time:.1f} s = {result.steps_per_second:.0f} steps/s, bag {bag}", file=sys.stderr,
              flush=True)
    return runs


def write_figures(runs: dict[str, RecordedRun], out: Path) -> list[Path]:
    """fig03 … fig11 in the paper's arrangement (+ fig04–06 of the disturbed ABC run)."""
    import matplotlib.pyplot as plt

    figs: dict[str, Figure] = {}
    r = runs.get
    if run := r("fig03_dull"):
        figs["fig03.png"] = plot_tracking(run.trajectory, run.cfg,
                                          "Fig 3 — tracking errors, dull controller (+20 % plant)")
    for name, suffix, what in (("fig04_abc", "", "no disturbance"), ("fig04_abc_noise", "_noise", "d = randn")):
        run = r(name)
        if run:
            figs[f"fig04{suffix}.png"] = plot_tracking(run.trajectory, run.cfg, f"Fig 4 — tracking errors, ABC, {what}")
            figs[f"fig05{suffix}.png"] = plot_estimates(run.trajectory, run.cfg,
                                                        f"Fig 5 — parameter estimates, ABC, {what}")
            figs[f"fig06{suffix}.png"] = plot_control(run.trajectory, f"Fig 6 — control forces, ABC, {what}")
    if run := r("fig07_step"):
        figs["fig07.png"] = plot_tracking(run.trajectory, run.cfg,
                                          "Fig 7 — tracking errors under a step, ABC without robust term")
    if run := r("fig08_step_robust"):
        figs["fig08.png"] = plot_tracking(run.trajectory, run.cfg, with_run_values(
            "Fig 8 — tracking errors under a step, ABC with robust term ρ = {rho}", run.cfg))
    park, abc = r("fig09_park"), r("fig04_abc_noise")
    if park:
        figs["fig09.png"] = plot_tracking(park.trajectory, park.cfg, "Fig 9 — tracking errors, Park's controller",
                                          compare=abc.trajectory if abc else None, labels=("Park", "ABC"))
        figs["fig10.png"] = plot_estimates(park.trajectory, park.cfg, "Fig 10 — parameter estimates, Park's controller",
                                           compare=abc.trajectory if abc else None, labels=("Park", "ABC"))
        figs["fig11.png"] = plot_control(park.trajectory, "Fig 11 — control forces, Park's controller")
    for name, base, what in (("ls_noise", "fig04_abc_noise", "d = randn"),
                             ("ls_step_robust", "fig08_step_robust", "step of {step} at t = {step_time}, ρ = {rho}")):
        ls, grad = r(name), r(base)
        if ls:
            figs[f"{name}_estimates.png"] = plot_estimates(
                ls.trajectory, ls.cfg,
                f"Estimates, least squares vs the gradient law (eq. 16), {with_run_values(what, ls.cfg)}",
                compare=grad.trajectory if grad else None, labels=("least squares", "gradient (eq. 16)"))
    paths = []
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        paths.append(out / name)
    return paths


def _rel(m: EstimateMetrics, names: tuple[str, ...]) -> float:
    """Largest relative error of the estimates ``names`` in ``m``."""
    return max(abs(float(m.estimate_errors[n])) for n in names)


def _within_5_percent(w: RateMetrics) -> Criterion:
    """The final |Ω̂ − Ω_z| against 5 % of the run's true rate."""
    return Criterion("final |Ω̂ − Ω_z|", abs(w.error_rad_s), 0.05 * abs(w.true_rad_s),
                     f"5 % of the true rate, {w.true_rad_s:.4g} rad/s", " rad/s")


def check_claims(metrics: dict[str, RunMetrics], runs: dict[str, RecordedRun]) -> list[Claim]:
    """The paper's claims with the numbers that decide them."""
    claims = []
    abc, dull = metrics.get("fig04_abc"), metrics.get("fig03_dull")
    if abc and dull:
        a, d = max(abc.rms_e1_last_quarter), min(dull.rms_e1_last_quarter)
        claims.append(Claim.decided(
            "ABC's tracking error converges near zero and is far below the dull controller's (Figs 3, 4).",
            Criterion("RMS e1 over the last quarter, ABC", a, min(1e-3, 0.01 * d),
                      f"1e-3 and 1 % of the dull controller's {d:.2e}"), f"Ratio {d / a:.0f}."))
    if abc:
        abc_estimates = abc.require_estimates()
        w = abc_estimates.omega_z
        claims.append(Claim.decided(
            "Ω̂ converges to the true Ω_z (within 5 % at the end of the undisturbed ABC run, Fig 5).",
            _within_5_percent(w), f"Ω̂ = {w.estimate_rad_s:.4f} rad/s."))
        k = _rel(abc_estimates, ("K_xx", "K_xy", "K_yy"))
        claims.append(Claim.decided("K̂ converges to the plant's K (Fig 5).",
                                    Criterion("largest relative error of K̂", k, 0.01, "1 %")))
        dmax = _rel(abc_estimates, ("D_xx", "D_xy", "D_yy"))
        run = runs["fig04_abc"]
        cfg = run.cfg
        w2 = np.diag(cfg.reference.frequency**2)
        predicted = cfg.plant.damping + 0.5 * cfg.dt * (cfg.plant.stiffness - w2)
        final = abc_estimates.final_estimates
        got = np.array([[final["D_xx"], final["D_xy"]], [final["D_xy"], final["D_yy"]]])
        dev = np.abs(got / predicted - 1).max()
        claims.append(Claim.decided(
            "D̂ converges to the plant's D (Fig 5).", Criterion("largest relative error of D̂", dmax, 0.1, "10 %"),
            f"Reason: u is held over each period h = "
            f"{cfg.dt:g} (zero-order hold); the half-period lag acts as extra damping and D̂ converges to "
            f"D + (h/2)(K − diag(ω1², ω2²)) = [[{predicted[0, 0]:.4f}, {predicted[0, 1]:.4f}], "
            f"[{predicted[1, 0]:.4f}, {predicted[1, 1]:.4f}]] (derived); measured D̂ is within "
            f"{100 * dev:.1f} % of that. The paper's continuous-time analysis has no hold."))
    noise = metrics.get("fig04_abc_noise")
    if noise:
        noise_estimates = noise.require_estimates()
        w = noise_estimates.omega_z
        claims.append(Claim.decided(
            "With the random disturbance the estimates still converge, Ω̂ included (Figs 4–6; one run, seed 1).",
            _within_5_percent(w),
            f"Ω̂ ends at {w.estimate_rad_s:.2f} rad/s; K̂ within "
            f"{100 * _rel(noise_estimates, ('K_xx', 'K_xy', 'K_yy')):.3f} %. The Coriolis force 2Ω_z q̇ ≈ 0.12 is "
            f"about a tenth of the noise (std 1.0), which the γ_Ω-law integrates; RMS e1 still "
            f"{max(noise.rms_e1_last_quarter):.1e}."))
    step, robust = metrics.get("fig07_step"), metrics.get("fig08_step_robust")
    step_claim = ("With the robust term the tracking error stays small after the step, clearly smaller than "
                  "without (Figs 7, 8).")
    if step and robust:
        robust_cfg = runs["fig08_step_robust"].cfg
        at, rho = robust_cfg.disturbance.step_time, as_float(robust_cfg.values["robust.rho"])
    if step and robust and (step.after_step is None or robust.after_step is None):
        claims.append(Claim(step_claim, None, f"the horizon ends before the step at t = {at:g}."))
    elif step and robust and step.after_step is not None and robust.after_step is not None:
        s, r_ = max(step.after_step.rms_e1), max(robust.after_step.rms_e1)
        sm, rm = max(step.after_step.max_e1), max(robust.after_step.max_e1)
        claims.append(Claim.decided(
            step_claim, Criterion(f"after t = {at:g}: RMS e1 with ρ = {rho:g}", r_, 0.5 * s,
                                  f"half of the {s:.2e} without"),
            f"{s / r_:.1f}× smaller; max |e1| {rm:.3f} vs {sm:.3f}. Ω̂ is lost in both runs, in different ways: "
            f"without ρ the step drives it to {step.require_estimates().omega_z.estimate_rad_s:.0f} rad/s; with "
            f"ρ = {rho:g} the sgn chatter under "
            f"the hold ruins it from the start ({_before_step(runs['fig08_step_robust']):.0f} rad/s just before "
            f"the step, {robust.require_estimates().omega_z.estimate_rad_s:.0f} rad/s at the end). One run each, "
            "seed-free."))
    park, abcn = metrics.get("fig09_park"), metrics.get("fig04_abc_noise")
    if park and abcn:
        po, ao = max(park.overshoot), max(abcn.overshoot)
        ps, as_ = max(park.settling_time), max(abcn.settling_time)
        pu, au = max(park.peak_u), max(abcn.peak_u)
        claims.append(Claim(
            "Park's controller shows a larger transient or slower settling than ABC under the same conditions "
            "(Figs 9–11).", po > 1.1 * ao or ps > 1.1 * as_,
            f"overshoot of e1: Park {po:.3f} vs ABC {ao:.3f}; settling time (|e1| < 0.02): {ps:.2f} vs {as_:.2f}; "
            f"peak |u| {pu:.0f} vs {au:.0f}. With like-for-like gains (λ = c1, K_v = c2, same γ) the two laws "
            f"differ only by ABC's −e1 term (and ρ = 0 here), so the responses nearly coincide; criterion: "
            f"Park > 1.1× ABC in overshoot or settling."))
    return claims


def step_seen(configs: Path, horizon: float | None) -> bool:
    """Does the study's horizon reach past the step of the step scenarios (``disturbance.step_time``)?"""
    cfg = LoopConfig.from_files(configs / "abc.yaml", configs / "scenarios" / "fig07_step.yaml",
                                overrides={} if horizon is None else {"horizon": horizon})
    return cfg.steps > cfg.disturbance.step_index(cfg.dt)


def _before_step(run: RecordedRun) -> float:
    """Ω̂ [rad/s] in the period before the step."""
    assert run.trajectory.estimates is not None
    k = max(run.cfg.disturbance.step_index(run.cfg.dt) - 1, 0)
    return float(run.trajectory.estimates[min(k, len(run.trajectory.time) - 1), 6] * run.cfg.physical.omega0)


def seed_claims(summary: list[dict[str, Any]], step_seen: bool) -> list[Claim]:
    """The paper's estimation and robustness claims, re-decided per estimator on the seeds.

    ``step_seen``: False if the horizon ends before the step (the step claims are then not assessed).
    The bounds come from each scenario's configuration (its true rate, ρ and step time, in the rows).
    """
    claims = []
    by = {(s["scenario"], s["estimator"]): s for s in summary}

    def within(row: dict[str, Any], what: str) -> Criterion:
        rate = abs(row["omega_true_rad_s"])
        return Criterion(f"RMS of the final Ω̂ error{what}", row["omega_error_rms_rad_s"], 0.05 * rate,
                         f"5 % of the true rate, {rate:g} rad/s", " rad/s")

    for est in ESTIMATORS:
        noise = by.get(("fig04_abc_noise", est))
        if noise:
            claims.append(Claim.decided(
                f"[{est}, {noise['seeds']} seeds] With the random disturbance Ω̂ converges (RMS final error < 5 % "
                f"of the rate).", within(noise, ""),
                f"Bound {noise['bound_rad_s']:.3g} rad/s; K̂ within {100 * noise['k_error_max']:.3g} %."))
        step, robust = by.get(("fig07_step", est)), by.get(("fig08_step_robust", est))
        if step and robust and not step_seen:
            for text in ("With the robust term the tracking error is smaller than without.", "Ω̂ survives the step."):
                claims.append(Claim(f"[{est}, {step['seeds']} seeds] {text}", None,
                                    f"the horizon ends before the step at t = {step['step_time']:g}."))
        elif step and robust:
            rho = robust["rho"]
            claims.append(Claim.decided(
                f"[{est}, {step['seeds']} seeds, step + noise] With the robust term the tracking error is smaller "
                f"than without.", Criterion(f"RMS e1 of the last quarter (mean over seeds) with ρ = {rho:g}",
                                            robust["rms_e1_last_quarter_mean"], step["rms_e1_last_quarter_mean"],
                                            "the same without ρ")))
            worst, which = max((step, " without ρ"), (robust, f" with ρ = {rho:g}"),
                               key=lambda r: r[0]["omega_error_rms_rad_s"])
            claims.append(Claim.decided(
                f"[{est}, {step['seeds']} seeds] Ω̂ survives the step (RMS final error < 5 % of the rate, with and "
                f"without ρ).", within(worst, which),
                f"Without ρ {step['omega_error_rms_rad_s']:.3g} rad/s, with ρ = {rho:g} "
                f"{robust['omega_error_rms_rad_s']:.3g} (bound {step['bound_rad_s']:.3g})."))
    return claims


ROBUST_SHARE = 0.95
"""A robustness claim holds when at least this share of the members meets its criterion."""


def robustness_study(configs: Path, out: Path, horizon: float | None, members: int, workers: int,
                     name: str = "robustness",
                     title: str = "Robustness: ±20 % on every plant coefficient, per member"
                     ) -> tuple[MonteCarloSpec, list[Row], Path]:
    """``config/montecarlo/<name>.yaml`` (``members`` per grid point) on the batch core; its report in out/<name>."""
    path = configs / "montecarlo" / f"{name}.yaml"
    doc = load_yaml(path.read_text())
    doc["members"] = members
    if horizon is not None:
        doc["fixed"]["horizon"] = horizon
    spec = parse_spec(doc, path.parent, path)
    engine = Engine(workers)
    print(f"{name} study: {spec.size} members ({members} × {len(spec.points)} grid points, batch core, "
          f"{engine.label})", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    shown = [-1]

    def progress(done: int, total: int) -> None:
        if 10 * done // total > shown[0]:
            shown[0] = 10 * done // total
            print(f"    members {done}/{total}", file=sys.stderr, flush=True)

    rows = run_study(spec, engine, progress=progress)
    report = write_mc_report(rows, spec, out / name, engine.label, time.monotonic() - t0, title=title)
    return spec, rows, report


LOOPS_TITLE = "The paper's loop against the industry's: ±20 % on every plant coefficient, 300 K"
PICKOFF_TITLE = "The loops behind a pick-off: ±20 % on every plant coefficient, 300 K"


def _monte_carlo_lines(spec: MonteCarloSpec, summary: list[dict[str, Any]], report: Path, what: str) -> list[str]:
    """A loops study's table: the rate error at the end, the share within 1 %, the force."""
    lines = ["", f"Monte Carlo ({spec.members} devices per loop{what}; every coefficient drawn within ±20 %, thermal "
             f"noise at 300 K, 10 rad/s, {spec.fixed.get('horizon', 0):g} ms from rest; "
             f"[{report.parent.name}/{report.name}]({report.parent.name}/{report.name})):", "",
             "| loop | abs(Ω̂/Ω_z − 1) at the end, p50 / p95 | within 1 % (95 % CI) | peak abs u_x, u_y (p50) |",
             "|---|---|---|---|"]
    for s in summary:
        p, (lo, hi) = s["percentiles"], s["interval"]
        error = p["omega_error_rel"]
        lines.append(f"| {s['label'].split('=', 1)[-1]} | {error[1]:.2g} / {error[2]:.2g} "
                     f"| {100 * s['success'] / s['members']:.1f} % ({100 * lo:.1f}–{100 * hi:.1f}) "
                     f"| {p['peak_u_x'][1]:.3g}, {p['peak_u_y'][1]:.3g} |")
    return lines


def loops_section(spec: MonteCarloSpec, rows: list[Row], report: Path, sheets: list[dict[str, Any]] | None,
                  pickoff: tuple[MonteCarloSpec, list[Row], Path] | None = None) -> list[str]:
    """The report's comparison of ABC + gradient, ABC + least squares and FTR: datasheet, Monte Carlo, verdicts.

    With ``pickoff`` (config/montecarlo/pickoff.yaml's study), the loops behind a pick-off as well.
    """
    summary = point_summary(rows, spec)
    lines = ["", "## The paper's loop against the industry's", "",
             "ABC + the gradient law, ABC + least squares and the conventional loop (law `ftr`: drive PLL + AGC, "
             "force-to-rebalance with quadrature nulling, the rate demodulated from the rebalance force; "
             "docs/ftr.md) on the same device."]
    if sheets:
        first: dict[str, Any] = next((s["allan"] for s in sheets if s.get("allan")), {})
        lines += ["", f"Datasheet (`gyro_characterize`, share/gyro_loop/datasheet.json: not re-run by `make run`; "
                  f"the Allan run {first.get('seconds', 0):g} s at {first.get('temperature_k', 0):g} K; the other "
                  "experiments on the paper's noise):", ""] + datasheet_table(sheets)
    lines += _monte_carlo_lines(spec, summary, report, "")
    if pickoff is not None:
        lines += _monte_carlo_lines(pickoff[0], point_summary(pickoff[1], pickoff[0]), pickoff[2],
                                    ", the exact state against a pick-off of 1e-14 and 1e-13 m/√Hz and the Kalman "
                                    "filter (docs/electronics.md)")
    lines += ["", "Which wins what (decided from the numbers above):", ""] + verdicts(summary, sheets)
    return lines


def verdicts(summary: list[dict[str, Any]], sheets: list[dict[str, Any]] | None) -> list[str]:
    """One sentence per figure of merit: the best loop, and by how much."""
    def best(values: dict[str, float], lowest: bool = True,
             intervals: dict[str, str] | None = None) -> tuple[str, str]:
        ranked = sorted(((v, k) for k, v in values.items() if np.isfinite(v)), reverse=not lowest)
        return ranked[0][1], ", ".join(f"{k} {v:.3g}{(intervals or {}).get(k, '')}" for v, k in ranked)

    out = []
    error = {s["label"].split("=", 1)[-1]: s["percentiles"]["omega_error_rel"][2] for s in summary}
    force = {s["label"].split("=", 1)[-1]: max(s["percentiles"]["peak_u_x"][1], s["percentiles"]["peak_u_y"][1])
             for s in summary}
    for what, values, lowest in (("rate error over the ±20 % devices (p95 of the relative error)", error, True),
                                 ("peak force (median over the devices, non-dimensional)", force, True)):
        name, ranked = best(values, lowest)
        out.append(f"- {what}: **{name}** ({ranked})")
    if sheets:
        names = {"gradient": "ABC + gradient", "least_squares": "ABC + least squares", "ftr": "FTR"}
        for what, key, lowest in (("angle random walk [°/√h]", ("allan", "arw_deg_sqrt_h"), True),
                                  ("efficiency (thermal limit / ARW)", ("allan", "efficiency"), False),
                                  ("bias instability [°/h]", ("allan", "bias_instability_deg_h"), True),
                                  ("zero-rate output, abs [rad/s]", ("zero_rate_output", "bias_rad_s"), True),
                                  ("bandwidth [Hz]", ("bandwidth", "f3db_hz"), False),
                                  ("start-up from rest [ms]", ("startup_time_ms",), True)):
            values = {}
            for s in sheets:
                v: Any = s
                for k in key:
                    v = v.get(k) if isinstance(v, dict) else None
                values[names.get(s["method"], s["method"])] = abs(float(v)) if v is not None else float("nan")
            bounds = key[-1] == "bias_instability_deg_h" and not any((s.get("allan") or {}).get("flicker", True)
                                                                     for s in sheets)
            if bounds:  # no flicker floor anywhere: upper bounds, not a ranking
                listed = ", ".join(f"{k} < {v:.3g}" for k, v in values.items() if np.isfinite(v))
                out.append(f"- {what}: no loop's Allan deviation reaches a flicker floor within the run; upper "
                           f"bounds {listed}")
            elif sum(np.isfinite(v) for v in values.values()) > 1:
                intervals = {}  # an efficiency is read with its 68 % interval: a short run's 1.1 is noise
                for s in sheets if key[-1] == "efficiency" else []:
                    interval = (s.get("allan") or {}).get("efficiency_interval")
                    if interval:
                        intervals[names.get(s["method"], s["method"])] = f" ({interval[0]:.2f}–{interval[1]:.2f})"
                name, ranked = best(values, lowest, intervals)
                out.append(f"- {what}: **{name}** ({ranked})")
    out.append("- what only ABC does: it identifies D and K (and separates d_xy from Ω_z: FTR reads "
               "Ω_z + (d_xy − d0_xy)/(2m), its zero-rate output); what only FTR does: it needs no model of the "
               "plant beyond the sense axis' nominal K_yy, and drives at resonance, where the Coriolis force per "
               "unit of drive force is ~Q times larger")
    return out


def load_datasheet(configs: Path) -> list[dict[str, Any]] | None:
    """The measured datasheet installed beside the configuration (share/gyro_loop/datasheet.json), if any."""
    path = configs.parent / "datasheet.json"
    if not path.is_file():
        return None
    sheets: list[dict[str, Any]] = json.loads(path.read_text())
    return sheets


def robustness_claims(spec: MonteCarloSpec, rows: list[Row], step_seen: bool) -> list[Claim]:
    """Robust tracking and Ω̂ convergence per law and estimator, decided on the members' distribution."""
    claims = []
    summary = point_summary(rows, spec)
    by_label: dict[str, list[dict[str, Any]]] = {}
    for s in summary:
        law_estimator = ", ".join(part for part in s["label"].split(", ") if not part.startswith("disturbance="))
        by_label.setdefault(law_estimator, []).append(s)
    for label, points in by_label.items():
        for what, metrics in (("tracking stays in the 2 % band (RMS e1 of the last quarter ≤ 0.02 on both axes, "
                               "no divergence)", ("rms_e1_last_quarter_x", "rms_e1_last_quarter_y")),
                              ("Ω̂ ends within 5 % of Ω_z", ("omega_error_rel",))):
            shares, texts, decided = [], [], True
            for s in points:
                ok = sum(all(meets(r, m, spec.criteria[m]) for m in metrics) for r in rows if r["point"] == s["point"])
                share = ok / s["members"]
                lo, hi = wilson(ok, s["members"])
                shares.append(share)
                texts.append(f"{s['label'].split('disturbance=')[-1]}: {100 * share:.1f} % "
                             f"(95 % CI {100 * lo:.1f}–{100 * hi:.1f}) of {s['members']}")
                decided &= step_seen or "step" not in s["label"]
            claims.append(Claim(
                f"[{label}, {points[0]['members']} members per case, ±20 % on each of k_xx … d_xy] Under the "
                f"uncertainty {what} in ≥ {100 * ROBUST_SHARE:.0f} % of the members.",
                min(shares) >= ROBUST_SHARE if decided else None,
                "; ".join(texts) + ("." if decided else " (not decided: the horizon ends before the step).")))
    return claims


def _step_rhos(spec: MonteCarloSpec) -> list[float]:
    """The robust term's ρ of the study's grid points that have a step."""
    rhos = set()
    for point in spec.points:
        values = spec.base_values | spec.fixed | point
        amplitude = values["disturbance.step_amplitude"]
        if isinstance(amplitude, (list, tuple)) and any(as_float(a) for a in amplitude):
            rhos.add(as_float(values["robust.rho"]))
    return sorted(rhos)


def _fmt(v: list[float], f: str = ".2e") -> str:
    return " / ".join(format(x, f) for x in v)


def write_report(runs: dict[str, RecordedRun], metrics: dict[str, RunMetrics], claims: list[Claim], out: Path,
                 wall: float, figures: list[Path], seeds: list[dict[str, Any]] | None = None,
                 robust: tuple[MonteCarloSpec, list[Row], Path] | None = None,
                 loops: list[str] | None = None) -> Path:
    """report.md: settings, metrics table, claims."""
    cfg = runs[next(iter(runs))].cfg
    lines = ["# gyro_loop — the paper's simulation study through the ROS 2 graph", "",
             f"Every scenario ran through plant, controller, estimator and recorder nodes (one process, "
             f"EventsExecutor, deterministic lockstep), was recorded to an mcap bag and analysed from the bag. "
             f"dt = {cfg.dt:g}, horizon = {cfg.steps * cfg.dt:g} (non-dimensional; 1 = 1/ω0 = 1 ms), "
             f"{cfg.steps} steps per scenario; whole study {wall:.0f} s wall time.", "",
             "## Metrics", "",
             "Per axis x / y. e1 = q − q_d in units of q0 = 1 µm; u non-dimensional; settling: first time after "
             f"which |e1| < 0.02 for good (nan: never); Ω̂ at the end, in rad/s (true "
             f"{float(cfg.plant.omega_z) * cfg.physical.omega0:g} rad/s).", "",
             "| scenario | RMS e1 whole run | RMS e1 last quarter | max abs e1 last quarter | settling time "
             "| overshoot | peak abs u | Ω̂ [rad/s] (error) | K̂ max error | D̂ max error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for sc in SCENARIOS:
        m = metrics.get(sc.name)
        if m is None:
            continue
        est = ("—", "—", "—")
        if m.estimates is not None:
            w = m.estimates.omega_z
            est = (f"{w.estimate_rad_s:.3f} ({100 * w.relative_error:+.1f} %)",
                   f"{100 * _rel(m.estimates, ('K_xx', 'K_xy', 'K_yy')):.3f} %",
                   f"{100 * _rel(m.estimates, ('D_xx', 'D_xy', 'D_yy')):.0f} %")
        label = with_run_values(sc.label, runs[sc.name].cfg)
        lines.append(f"| {sc.name}: {label} | {_fmt(m.rms_e1)} | {_fmt(m.rms_e1_last_quarter)} | "
                     f"{_fmt(m.max_e1_last_quarter)} | {_fmt(m.settling_time, '.2f')} | "
                     f"{_fmt(m.overshoot, '.3f')} | {_fmt(m.peak_u, '.0f')} | {est[0]} | {est[1]} | {est[2]} |")
    lines += ["", "Ω̂ at the end with the estimator's 1σ and the run's Cramér–Rao bound:", ""]
    lines += [f"- {name}: {format_omega(m.estimates.omega_z)}" for name, m in metrics.items()
              if m.estimates is not None]
    if seeds:
        lines += ["", f"## The rate estimate on {seeds[0]['seeds']} seeds", "",
                  "Each estimator × scenario × seed through the pure loop (which the graph equals bit for bit). "
                  "The step scenarios add the paper's randn (std 1 per period) to the step, so that seeds matter. "
                  "Least squares runs with the controller's adapted correction (`correction.gamma` = 100). "
                  "Bound: the Cramér–Rao bound of each run (1σ), averaged over the seeds.", ""]
        lines += seeds_table(seeds)
    if robust is not None:
        spec, rows, report = robust
        lines += ["", f"## Robustness on {len(rows)} members", "",
                  f"Batch core (every member equals its single run bit for bit), {spec.members} members per case: "
                  "k_xx, k_yy, k_xy, d_xx, d_yy, d_xy of the true plant each drawn uniformly within ±20 % of the "
                  "nominal, a noise seed per member (d = randn per period); with the step the robust term is on "
                  f"(ρ = {', '.join(f'{r:g}' for r in _step_rhos(spec))}). Success: {criteria_text(spec)}. "
                  "Table, figures and the worst members (each with "
                  f"the command that re-runs it through the ROS graph): [{report.parent.name}/{report.name}]"
                  f"({report.parent.name}/{report.name}).", "", summary_markdown(point_summary(rows, spec), spec),
                  "", f"![ECDF]({report.parent.name}/ecdf.png)"]
    lines += loops or []
    lines += ["", "## The paper's claims", "",
              "A claim marked [estimator, N seeds] is decided on the seed study; the others on one run each "
              "(seed 1 where noise is drawn).", ""]
    for c in claims:
        lines.append(f"- **{c.verdict}** — {c.text} {c.evidence}")
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def reproduce(out: Path, configs: Path | None = None, horizon: float | None = None,
              names: list[str] | None = None, seeds: int = len(SEEDS), members: int = MEMBERS,
              workers: int = 1, loop_members: int = LOOP_MEMBERS) -> tuple[dict[str, RunMetrics], list[Claim]]:
    """Run the whole study into ``out``; return (metrics per scenario, claims).

    With ``seeds`` > 0, also the seed study (``seed_study``) of that many seeds; with ``members`` > 0,
    the robustness study (``robustness_study``) with that many members per grid point; with
    ``loop_members`` > 0, the comparison of the loops (config/montecarlo/loops.yaml, and behind a pick-off
    config/montecarlo/pickoff.yaml) with that many.
    """
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    configs = configs or config_dir()
    runs = run_scenarios(out, configs, horizon, names)
    metrics = {name: summarize(run.trajectory, run.cfg) for name, run in runs.items()}
    claims = check_claims(metrics, runs)
    summary = None
    if seeds > 0:
        print(f"seed study: {seeds} seeds × {len(ESTIMATORS)} estimators × 3 scenarios (pure loop, all cores)",
              file=sys.stderr, flush=True)

        def progress(done: int, total: int) -> None:
            if done % 10 == 0 or done == total:
                print(f"    seed runs {done}/{total}", file=sys.stderr, flush=True)

        rows = seed_study(configs, list(SEEDS)[:seeds], horizon, progress=progress)
        (out / "seeds.json").write_text(json_text(rows))
        summary = summarize_seeds(rows)
        claims += seed_claims(summary, step_seen(configs, horizon))
    robust = None
    if members > 0:
        spec, rows, robust_report = robustness_study(configs, out, horizon, members, workers)
        claims += robustness_claims(spec, rows, step_seen(configs, horizon))
        robust = (spec, rows, robust_report)
    loops = None
    if loop_members > 0:  # its horizon is its own: FTR needs ~100 ms from rest, whatever the study's
        spec, rows, loops_report = robustness_study(configs, out, None, loop_members, workers, "loops", LOOPS_TITLE)
        pickoff = robustness_study(configs, out, None, loop_members, workers, "pickoff", PICKOFF_TITLE)
        loops = loops_section(spec, rows, loops_report, load_datasheet(configs), pickoff)
    if horizon is not None and horizon < PAPER_HORIZON:  # a failed claim may hold by t = 40: not decided
        claims = [c if c.holds is not False else
                  Claim(c.text, None, f"not decided (horizon T = {horizon:g} < {PAPER_HORIZON:g}, the paper's): "
                        f"{c.evidence}") for c in claims]
    figures = write_figures(runs, out)
    wall = time.monotonic() - t0
    (out / "metrics.json").write_text(json_text({name: m.to_dict() for name, m in metrics.items()}, indent=2))
    write_report(runs, metrics, claims, out, wall, figures, summary, robust, loops)
    return metrics, claims


@interruptible("gyro_reproduce")
def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_reproduce``."""
    parser = argparse.ArgumentParser(prog="gyro_reproduce", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory (default: out)")
    parser.add_argument("--horizon", type=float, help="override every scenario's run length")
    parser.add_argument("--only", nargs="*", choices=[s.name for s in SCENARIOS], help="run only these")
    parser.add_argument("--seeds", type=int, default=len(SEEDS),
                        help=f"seeds per estimator and scenario in the seed study (default {len(SEEDS)}; 0 = none)")
    parser.add_argument("--members", type=int, default=MEMBERS,
                        help=f"members per case in the robustness study (default {MEMBERS}; 0 = none)")
    parser.add_argument("--loop-members", type=int, default=LOOP_MEMBERS,
                        help=f"devices per loop in the comparison of the loops (default {LOOP_MEMBERS}; 0 = none)")
    parser.add_argument("--workers", type=int, default=default_workers(),
                        help="worker processes for the robustness study (default: one per core)")
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    try:
        metrics, claims = reproduce(args.out, horizon=args.horizon, names=args.only, seeds=args.seeds,
                                    members=args.members, workers=args.workers, loop_members=args.loop_members)
    except (ParameterError, BagError) as exc:
        return error("gyro_reproduce", exc, ExitCode.BAD_INPUT)
    except GraphError as exc:
        return error("gyro_reproduce", exc, ExitCode.FAILURE)
    print(f"\n{'scenario':20s} {'RMS e1 last quarter (x / y)':>30s} {'peak |u|':>9s} {'Ω̂ [rad/s]':>12s}")
    for name, m in metrics.items():
        w = f"{m.estimates.omega_z.estimate_rad_s:12.4f}" if m.estimates is not None else f"{'—':>12s}"
        print(f"{name:20s} {m.rms_e1_last_quarter[0]:14.3e} / {m.rms_e1_last_quarter[1]:.3e} "
              f"{max(m.peak_u):9.0f} {w}")
    print(f"\n{args.out}/report.md, metrics.json and figures written in {time.monotonic() - t0:.1f} s")
    for c in claims:
        print(f"  [{c.verdict}] {c.text}")
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())
