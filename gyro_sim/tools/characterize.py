"""gyro_characterize: the experiments of a gyroscope datasheet, run on the compiled core and recorded.

For each estimator method: a staircase of constant rates (scale factor, nonlinearity), the
zero-rate output over seeds (bias, repeatability), sines of 10 ± 5 rad/s (Bode plot, −3 dB
bandwidth, group delay) and a long constant-rate run on the paper's noise (Allan deviation:
angle random walk, bias instability). Least squares is characterized with forgetting
λ = 0.999 (a memory of ~1,000 periods = 1 ms of physical time): with all the data it has no
bandwidth at all. Writes datasheet.md, datasheet.json, allan.png, bode.png and the bags.

The runs use the compiled core, which equals the node graph bit for bit, and write the bag
the graph's recorder would (``gyro_sim.bag.simulated``); ``--graph`` runs them through the
node graph instead (the same numbers, ~1,000× slower).
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from gyro_sim.bag.simulated import write_bag
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.model import OMEGA_INDEX, Vector
from gyro_sim.core.parameters import ParameterError, Value, as_float
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.cli import default_config, error
from gyro_sim.tools.figures_of_merit import allan, bandwidth, scale_factor, sine_response

METHODS: dict[str, dict[str, Value]] = {
    "gradient": {},
    "least_squares": {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0],
                      "estimator.forgetting": 0.999},
}
STAIRCASE = (-100.0, -50.0, -20.0, 0.0, 20.0, 50.0, 100.0)
"""Constant rates [rad/s] of the scale-factor staircase (full scale 100 rad/s)."""
SINE_HZ = (25.0, 50.0, 100.0, 200.0, 400.0, 800.0, 1600.0)
"""Frequencies of the rate sines [Hz of physical time]: 25 Hz is 40 time units a period."""
LENGTHS = {"staircase": 5.0, "zero_rate": 5.0, "sine_min": 20.0, "sine_periods": 2.5, "allan": 200.0}
"""Run lengths (time units = ms of physical time); ``--quick`` divides them by 5."""
NOISE: dict[str, Value] = {"disturbance.noise_std": 1.0, "disturbance.sample_time": 0.001}


def run(out: Path, method: str, name: str, overrides: dict[str, Value],
        graph: bool = False) -> tuple[Vector, Vector, Vector] | None:
    """One recorded run; (time [s], true rate, Ω̂) in physical units, or None if it diverged."""
    bag = out / "bags" / f"{method}_{name}"
    if bag.exists():
        shutil.rmtree(bag)
    if graph:
        from gyro_sim.graph import GraphError, run_graph

        try:
            result = run_graph([default_config()], overrides={**METHODS[method], **overrides}, bag=bag)
        except GraphError as exc:
            print(f"    {method} {name}: failed ({exc})", file=sys.stderr, flush=True)
            return None
        cfg, traj = result.cfg, result.trajectory
    else:
        cfg = LoopConfig.from_files(default_config(), overrides={**METHODS[method], **overrides})
        members = Members([cfg])
        members.run(record=True)
        traj = members.trajectories()[0]
        why = divergence(cfg, traj)
        if why:
            print(f"    {method} {name}: failed ({why})", file=sys.stderr, flush=True)
            return None
        write_bag(bag, cfg, traj)
    assert traj.estimates is not None
    w0 = cfg.physical.omega0
    return traj.time / w0, cfg.rate.at(traj.time) * w0, traj.estimates[:, OMEGA_INDEX] * w0


def divergence(cfg: LoopConfig, traj: Trajectory) -> str:
    """Why the nodes' safety checks would have stopped the run ('' if they would not)."""
    bound = as_float(cfg.values["safety.max_state"])
    norms = np.sqrt(np.sum(traj.state * traj.state, axis=1))
    if not np.all(norms <= bound):
        return f"the state diverged at step {int(np.argmin(norms <= bound))} (safety.max_state = {bound:g})"
    limit = as_float(cfg.values["safety.max_estimate"])
    if traj.estimates is not None and not np.all(np.abs(traj.estimates) <= limit):
        return f"the estimates diverged (safety.max_estimate = {limit:g})"
    return ""


def characterize(out: Path, method: str, quick: bool = False, graph: bool = False) -> dict[str, Any]:
    """All experiments for one estimator method (``quick``: a fifth of the lengths, three sines)."""
    runner = functools.partial(run, graph=graph)
    t0 = time.monotonic()
    scale = 0.2 if quick else 1.0
    length = {k: v * scale if k != "sine_periods" else v for k, v in LENGTHS.items()}
    for k in ("staircase", "zero_rate"):  # past least squares' prior (estimator.prior_time = 1)
        length[k] = max(length[k], 2.0)
    sines = SINE_HZ[2:5] if quick else SINE_HZ
    sheet: dict[str, Any] = {"method": method}
    finals = []
    for rate in STAIRCASE:
        r = runner(out, method, f"sf_{rate:+.0f}", {"horizon": length["staircase"], "physical.omega_z": rate})
        finals.append(np.nan if r is None else r[2][-1])
    if np.all(np.isfinite(finals)):
        sf = scale_factor(np.array(STAIRCASE), np.array(finals), max(abs(x) for x in STAIRCASE))
        sheet["scale_factor"] = {k: v for k, v in asdict(sf).items() if k != "residuals"}
    else:
        sheet["scale_factor"] = None
    zero = [r[2][-1] for seed in range(1, 6)
            if (r := runner(out, method, f"zro_{seed}", {"horizon": length["zero_rate"], "physical.omega_z": 0.0,
                                                    "disturbance.seed": seed, **NOISE})) is not None]
    sheet["zero_rate_output"] = {"bias_rad_s": float(np.mean(zero)), "repeatability_rad_s": float(np.std(zero, ddof=1)),
                                 "seeds": len(zero)} if len(zero) > 1 else None
    ratios, phases = [], []
    for f in sines:
        horizon = round(max(length["sine_min"], length["sine_periods"] * 1000.0 / f), 3)  # 1 unit = 1 ms
        r = runner(out, method, f"sine_{f:.0f}", {"horizon": horizon, "rate.profile": "sine", "rate.amplitude": 5.0,
                                               "rate.frequency": f})
        if r is None:
            ratios.append(np.nan)
            phases.append(np.nan)
            continue
        t, rate_in, rate_out = r
        tail = 6 * len(t) // 10  # the last 40 %, past the start-up transient
        ratio, phase = sine_response(t[tail:], rate_in[tail:], rate_out[tail:], f)
        ratios.append(ratio)
        phases.append(phase)
    sheet["bode"] = {"frequency_hz": list(sines), "amplitude_ratio": ratios, "phase_deg": phases}
    bw = bandwidth(np.array(sines), np.array(ratios), np.array(phases)) if np.all(np.isfinite(ratios)) else None
    sheet["bandwidth"] = None if bw is None else asdict(bw)
    r = runner(out, method, "allan", {"horizon": length["allan"], "physical.omega_z": 10.0, **NOISE})
    if r is not None:
        t, _, rate_out = r
        settle = len(t) // 10  # leave out the start-up transient
        result = allan(rate_out[settle:], 1.0 / (t[1] - t[0]), white_from_s=10e-3 * scale)
        sheet["allan"] = {"taus_s": result.taus_s.tolist(), "adev_rad_s": result.adev_rad_s.tolist(),
                          "arw_deg_sqrt_h": result.arw_deg_sqrt_h,
                          "bias_instability_deg_h": result.bias_instability_deg_h,
                          "floor_reached": result.floor_reached}
    else:
        sheet["allan"] = None
    sheet["wall_s"] = time.monotonic() - t0
    return sheet


def _cell(value: float | None, fmt: str) -> str:
    return "—" if value is None or not np.isfinite(value) else format(value, fmt)


def datasheet_table(sheets: list[dict[str, Any]]) -> list[str]:
    """The datasheet as a markdown table, one column per method."""
    def get(s: dict[str, Any], *keys: str) -> float | None:
        v: Any = s
        for k in keys:
            if v is None:
                return None
            v = v.get(k)
        return None if v is None else float(v)

    rows: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("scale factor", lambda s: _cell(get(s, "scale_factor", "scale_factor"), ".6f")),
        ("nonlinearity [ppm of 100 rad/s]", lambda s: _cell(get(s, "scale_factor", "nonlinearity_ppm"), ".3g")),
        ("zero-rate output [rad/s]", lambda s: _cell(get(s, "zero_rate_output", "bias_rad_s"), "+.3g")),
        ("ZRO repeatability, 1σ over seeds [rad/s]",
         lambda s: _cell(get(s, "zero_rate_output", "repeatability_rad_s"), ".3g")),
        ("bandwidth, −3 dB [Hz]", lambda s: _cell(get(s, "bandwidth", "f3db_hz"), ".4g")),
        ("group delay [µs]", lambda s: _cell(1e6 * (get(s, "bandwidth", "group_delay_s") or np.nan), ".4g")),
        ("angle random walk [°/√h]", lambda s: _cell(get(s, "allan", "arw_deg_sqrt_h"), ".3g")),
        ("bias instability [°/h]", lambda s: ("" if (s.get("allan") or {}).get("floor_reached") else "< ")
         + _cell(get(s, "allan", "bias_instability_deg_h"), ".3g")),
        ("experiments' wall time [s]", lambda s: _cell(get(s, "wall_s"), ".0f")),
    ]
    lines = ["| figure of merit | " + " | ".join(s["method"] for s in sheets) + " |",
             "|---|" + "---|" * len(sheets)]
    lines += [f"| {name} | " + " | ".join(fn(s) for s in sheets) + " |" for name, fn in rows]
    return lines


def plot_allan(sheets: list[dict[str, Any]], path: Path) -> None:
    """Allan deviation of Ω̂ [°/h] against τ [s], log-log, with the −1/2 slope of the ARW."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for n, s in enumerate(sheets):
        a = s.get("allan")
        if not a:
            continue
        taus, adev = np.array(a["taus_s"]), np.array(a["adev_rad_s"]) * 180 / np.pi * 3600
        ax.loglog(taus, adev, "o-", ms=3, color=f"C{n}", label=f"{s['method']} (ARW {a['arw_deg_sqrt_h']:.3g} °/√h)")
        arw_deg_s = a["arw_deg_sqrt_h"] / 60.0  # °/s·√s
        ax.loglog(taus, arw_deg_s / np.sqrt(taus) * 3600, ":", color=f"C{n}", lw=1)
    ax.set_xlabel("averaging time τ [s of physical time]")
    ax.set_ylabel("Allan deviation of Ω̂  [°/h]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Allan deviation, constant 10 rad/s, d = randn (dotted: slope −1/2)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bode(sheets: list[dict[str, Any]], path: Path) -> None:
    """Amplitude ratio [dB] and phase [deg] of Ω̂ against a sine rate, log frequency axis."""
    import matplotlib.pyplot as plt

    fig, (amp, ph) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    for n, s in enumerate(sheets):
        b = s["bode"]
        f = np.array(b["frequency_hz"])
        amp.semilogx(f, 20 * np.log10(np.array(b["amplitude_ratio"], dtype=float)), "o-", color=f"C{n}",
                     label=s["method"])
        ph.semilogx(f, b["phase_deg"], "o-", color=f"C{n}")
        bw = s.get("bandwidth")
        if bw and np.isfinite(bw["f3db_hz"]):
            amp.axvline(bw["f3db_hz"], color=f"C{n}", ls=":", lw=1)
    amp.axhline(-3.0, color="0.5", ls="--", lw=0.8)
    amp.set_ylabel("|Ω̂ / Ω_z|  [dB]")
    ph.set_ylabel("phase [deg]")
    ph.set_xlabel("rate frequency [Hz of physical time]")
    for ax in (amp, ph):
        ax.grid(True, which="both", alpha=0.3)
    amp.legend(fontsize=8)
    amp.set_title("Rate channel: sine rates of 10 ± 5 rad/s (dotted: −3 dB)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_characterize``."""
    parser = argparse.ArgumentParser(prog="gyro_characterize", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/characterize"))
    parser.add_argument("--methods", nargs="*", choices=list(METHODS), default=list(METHODS))
    parser.add_argument("--quick", action="store_true", help="a fifth of the run lengths, three sines (a smoke test)")
    parser.add_argument("--graph", action="store_true", help="run the experiments through the node graph (DDS)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    sheets = []
    try:
        for method in args.methods:
            print(f"[{method}] staircase, zero-rate output, sines, Allan run ...", file=sys.stderr, flush=True)
            sheets.append(characterize(args.out, method, args.quick, args.graph))
            print(f"    {method}: {sheets[-1]['wall_s']:.0f} s", file=sys.stderr, flush=True)
    except ParameterError as exc:
        return error("gyro_characterize", exc, ExitCode.BAD_INPUT)
    table = datasheet_table(sheets)
    (args.out / "datasheet.json").write_text(json.dumps(sheets, indent=1))
    (args.out / "datasheet.md").write_text("# gyro_loop — datasheet of the default configuration\n\n"
                                           + "\n".join(table) + "\n\n![Allan](allan.png)\n\n![Bode](bode.png)\n")
    plot_allan(sheets, args.out / "allan.png")
    plot_bode(sheets, args.out / "bode.png")
    print("\n".join(table))
    print(f"\nwrote {args.out}/datasheet.md, datasheet.json, allan.png, bode.png")
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())
