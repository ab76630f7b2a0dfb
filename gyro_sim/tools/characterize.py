"""gyro_characterize: the experiments of a gyroscope datasheet, run on the compiled core and recorded.

For each estimator method: a staircase of constant rates (scale factor, nonlinearity), the
zero-rate output over seeds (bias, repeatability) and sines of 10 ± 5 rad/s (Bode plot, −3 dB
bandwidth, group delay) on the paper's noise, and a long static run of the physical gyro (thermal
noise at ``--temperature``, 1,000 s of physical time by default) streamed through the rate output
that 'imu' publishes: its Allan deviation gives the angle random walk with its interval, the bias
instability (IEEE 952's min/0.664 and the raw minimum with its τ), the rate random walk and the
thermal limit with the efficiency. Every experiment reads the rate output, what 'imu' publishes
(least squares: all nine parameters re-estimated over ``estimator.output_time``, 10 ms; the
gradient law: its Ω̂_z), so bandwidth and noise are those of one sensor signal. Writes datasheet.md,
datasheet.json, allan.png, bode.png, imu_<method>.yaml (Kalibr's keys) and the bags (the Allan
run's: ``/imu`` alone).

The runs use the compiled core, which equals the node graph bit for bit, and write the bag
the graph's recorder would (``gyro_sim.bag.simulated``); ``--graph`` runs them through the
node graph instead (the same numbers, ~1,000× slower).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gyro_sim.bag.paths import remove_earlier_bag
from gyro_sim.bag.simulated import ImuBag, write_bag
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.machine import usable_cores
from gyro_sim.core.model import OMEGA_INDEX, Vector
from gyro_sim.core.parameters import ParameterError, Value, check_value, read_parameter_file
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import limit_name, pickoff_limits, run_arw_limit, thermal_arw_limit
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.loop.metrics import settling_time
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import ImuCodec
from gyro_sim.tools.cli import OutputError, default_config, error, interruptible, json_text, output_dir
from gyro_sim.tools.figures_of_merit import (
    LOCK_TIME,
    AllanResult,
    allan_start_samples,
    bandwidth,
    efficiency_interval,
    output_allan,
    scale_factor,
    sine_response,
)

METHODS: dict[str, dict[str, Value]] = {
    "gradient": {},
    "least_squares": {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0]},
    "ftr": {"law": "ftr", "estimator.method": "demodulator"},
    "kalman": {"estimator.method": "kalman", "readout.position_noise": 1e-14},
}
STARTUP_BAND = 0.01
"""The start-up time: until the rate output stays within this fraction of the staircase's largest rate."""
STAIRCASE = (-100.0, -50.0, -20.0, 0.0, 20.0, 50.0, 100.0)
"""Constant rates [rad/s] of the scale-factor staircase (full scale 100 rad/s)."""
SINE_HZ = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
"""Frequencies of the rate sines [Hz of physical time]: 2 Hz is 500 time units a period."""
LENGTHS = {"staircase": 5.0, "zero_rate": 5.0, "sine_min": 20.0, "sine_periods": 2.5}
"""Run lengths (time units = ms of physical time); ``--quick`` divides them by 5."""
ALLAN_SECONDS, QUICK_ALLAN_SECONDS = 1000.0, 2.0
"""The Allan run [s of physical time]: 10⁹ control periods, ~30 min for least squares; --quick: 2 s."""
ALLAN_IMU_RATE = 100.0
"""Rate of the Allan run's 'imu' [Hz] (1,000 s: 100,000 messages, ~35 MB of bag)."""
PROGRESS_EVERY = 10.0
"""Seconds between progress lines of the Allan run."""
NOISE: dict[str, Value] = {"disturbance.noise_std": 1.0, "disturbance.sample_time": 0.001}


@dataclass(frozen=True)
class Setup:
    """What a method's experiments run on: the parameter files and the method's overrides.

    Attributes:
        method: A key of ``METHODS``.
        files: The default configuration, then the ``--config`` overlays (a device preset).
        overrides: ``METHODS[method]`` less what the overlays set (a preset's correction.gamma is its own).
    """

    method: str
    files: tuple[Path, ...]
    overrides: dict[str, Value]

    @classmethod
    def of(cls, method: str, overlays: Sequence[Path] = ()) -> Setup:
        """The setup of ``method`` over ``overlays`` (ParameterError: an overlay is not a parameter file)."""
        given = {name for path in overlays for block in read_parameter_file(path).values() for name in block}
        overrides = {k: v for k, v in METHODS[method].items() if k not in given or k == "estimator.method"}
        return cls(method, (default_config(), *overlays), overrides)


def run(out: Path, setup: Setup, name: str, overrides: dict[str, Value],
        graph: bool = False, keep_bag: bool = True) -> tuple[Vector, Vector, Vector, float] | None:
    """One run, recorded to a bag if ``keep_bag`` (the graph's always).

    Returns (time [s], true rate, rate output, peak |u| [N]) in SI units, or None if it diverged.
    """
    method = setup.method
    bag = out / "bags" / f"{method}_{name}"
    remove_earlier_bag(bag)
    if graph:
        from gyro_sim.graph import GraphError, run_graph

        try:
            result = run_graph(list(setup.files), overrides={**setup.overrides, **overrides}, bag=bag)
        except GraphError as exc:
            print(f"    {method} {name}: failed ({exc})", file=sys.stderr, flush=True)
            return None
        cfg, traj = result.cfg, result.trajectory
    else:
        cfg = LoopConfig.from_files(*setup.files, overrides={**setup.overrides, **overrides})
        members = Members([cfg])
        members.run(record=True)
        traj = members.trajectories()[0]
        why = members.divergence()
        if why:
            print(f"    {method} {name}: failed ({why})", file=sys.stderr, flush=True)
            return None
        if keep_bag:
            write_bag(bag, cfg, traj)
    assert traj.estimates is not None
    p = cfg.physical
    output = traj.rate_output[:, 0] if traj.rate_output is not None else traj.estimates[:, OMEGA_INDEX]
    peak = float(np.abs(traj.control).max()) * p.mass * p.q0 * p.omega0**2
    return traj.time / p.omega0, cfg.rate.at(traj.time) * p.omega0, output * p.omega0, peak


def allan_config(setup: Setup, seconds: float, temperature: float, drift_std: float) -> LoopConfig:
    """The static run's configuration: ``seconds`` of physical time at rest, at ``temperature`` [K].

    Raises:
        ParameterError: naming the option behind a bad value (checked before any experiment runs).
    """
    base = LoopConfig.from_files(*setup.files, overrides=setup.overrides)
    for option, name, value in (("--allan-seconds", "horizon", seconds * base.physical.omega0),
                                ("--temperature", "noise.temperature", temperature),
                                ("--drift-std", "drift.temperature_std", drift_std)):
        try:
            check_value(SCHEMA.specs[name], value)
        except ParameterError as exc:
            spec = SCHEMA.specs[name]
            if option == "--allan-seconds" and spec.maximum is not None:
                raise ParameterError(f"--allan-seconds {seconds:g}: allowed: > 0 and <= "
                                     f"{spec.maximum / base.physical.omega0:g} s of physical time (the horizon's "
                                     "bound)") from None
            raise ParameterError(f"{option} {value:g}: {exc}") from None
    return LoopConfig.from_files(*setup.files, overrides={
        **setup.overrides, "horizon": seconds * base.physical.omega0, "physical.omega_z": 0.0,
        "noise.temperature": temperature, "imu.rate": ALLAN_IMU_RATE, "disturbance.seed": 1,
        "drift.temperature_std": drift_std})


def allan_run(out: Path, setup: Setup, seconds: float, temperature: float,
              drift_std: float) -> dict[str, Any] | None:
    """The static run of the physical gyro: its 'imu' stream to a bag, the Allan deviation, a Kalibr file."""
    method = setup.method
    bag = out / "bags" / f"{method}_allan"
    remove_earlier_bag(bag)
    cfg = allan_config(setup, seconds, temperature, drift_std)
    members = Members([cfg])
    samples: list[NDArray[np.float64]] = []
    writer = ImuBag(bag, cfg)
    start = last = time.monotonic()

    def on_chunk(done: int, chunk: NDArray[np.float64]) -> None:
        nonlocal last
        samples.append(chunk[0].copy())
        writer.write(chunk[0])
        now = time.monotonic()
        if now - last >= PROGRESS_EVERY:
            print(f"    {method} allan: {done / cfg.steps:6.1%} of {seconds:g} s, ETA "
                  f"{(now - start) * (cfg.steps - done) / done:.0f} s", file=sys.stderr, flush=True)
            last = now

    try:
        members.run(chunk=65_536, mean_every=cfg.imu_periods, on_chunk=on_chunk, prefetch=True)
    finally:
        writer.close()
    if members.metric("diverged_at")[0] >= 0:
        print(f"    {method} allan: failed (the state diverged)", file=sys.stderr, flush=True)
        return None
    omega0 = cfg.physical.omega0
    rate = np.concatenate(samples)[:, 0] * omega0
    result = output_allan(rate, ALLAN_IMU_RATE, cfg)
    thermal = thermal_arw_limit(cfg)
    limit = run_arw_limit(cfg)
    limit_deg = None if limit is None else limit * DEG_PER_ROOT_HOUR
    kalibr = out / f"imu_{method}.yaml"
    kalibr.write_text(kalibr_yaml(result, method, temperature, seconds))
    return {"taus_s": result.taus_s.tolist(), "adev_rad_s": result.adev_rad_s.tolist(), "edf": result.edf.tolist(),
            "arw_deg_sqrt_h": result.arw_deg_sqrt_h, "arw_interval_deg_sqrt_h": list(result.arw_interval_deg_sqrt_h),
            "bias_instability_deg_h": result.bias_instability_deg_h,
            "bias_instability_interval_deg_h": list(result.bias_instability_interval_deg_h),
            "minimum_deg_h": result.minimum_deg_h,
            "minimum_tau_s": result.minimum_tau_s, "floor_reached": result.floor_reached,
            "flicker": result.flicker,
            "rate_random_walk_deg_h_sqrt_h": result.rate_random_walk_deg_h_sqrt_h,
            "rate_random_walk_interval_deg_h_sqrt_h": list(result.rate_random_walk_interval_deg_h_sqrt_h),
            "thermal_limit_deg_sqrt_h": None if thermal is None else thermal * DEG_PER_ROOT_HOUR,
            "limit_deg_sqrt_h": limit_deg, "limit_name": limit_name(cfg),
            "pickoff_limits_deg_sqrt_h": [[q, n] for q, n in pickoff_limits(cfg)],
            "efficiency": None if limit_deg is None else limit_deg / result.arw_deg_sqrt_h,
            "efficiency_interval": None if limit_deg is None else list(efficiency_interval(
                limit_deg, result.arw_interval_deg_sqrt_h)),
            "seconds": seconds, "temperature_k": temperature, "imu_rate_hz": ALLAN_IMU_RATE,
            "drift": None if cfg.drift is None else {"temperature_std_k": cfg.drift.temperature_std,
                                                     "time_constant_s": cfg.drift.time_constant,
                                                     "thermal_time_s": cfg.drift.thermal_time,
                                                     "coefficients_per_k": list(cfg.drift.coefficients)},
            "settle_s": allan_start_samples(cfg, ALLAN_IMU_RATE) / ALLAN_IMU_RATE,
            "wall_s": time.monotonic() - start, "kalibr": kalibr.name}


def kalibr_yaml(result: AllanResult, method: str, temperature: float, seconds: float) -> str:
    """Kalibr's imu.yaml from the Allan deviation (its continuous-time noise densities).

    gyroscope_noise_density is the ARW N in rad/s/√Hz (= rad/√s), gyroscope_random_walk the rate
    random walk K in rad/s²/√Hz; where the run never rises at +1/2, K's upper bound from the longest
    τ (σ(τ)·√(3/τ)). The gyro has no accelerometer ('imu' marks it unavailable): its keys carry a
    weightless variance, ``ImuCodec.UNMEASURED`` (m/s²)², as Kalibr needs numbers.
    """
    n = result.arw_deg_sqrt_h / DEG_PER_ROOT_HOUR
    rrw = result.rate_random_walk_deg_h_sqrt_h / (DEG_PER_ROOT_HOUR * 60.0)
    bound = not np.isfinite(rrw)
    if bound:
        rrw = float(result.adev_rad_s[-1] * np.sqrt(3.0 / result.taus_s[-1]))
    acc = float(np.sqrt(ImuCodec.UNMEASURED / ALLAN_IMU_RATE))
    return (f"# gyro_loop {method}: {seconds:g} s of physical time at {temperature:g} K, from the Allan deviation\n"
            f"# of the 'imu' stream (gyro_characterize). z axis only; no accelerometer ('imu' marks it\n"
            f"# unavailable; Kalibr wants numbers: a variance of {ImuCodec.UNMEASURED:g} (m/s^2)^2 at update_rate).\n"
            f"rostopic: /imu\n"
            f"update_rate: {ALLAN_IMU_RATE:g}\n"
            f"gyroscope_noise_density: {n:.6g}      # rad/s/sqrt(Hz): the ARW\n"
            f"gyroscope_random_walk: {rrw:.6g}      # rad/s^2/sqrt(Hz)"
            + (": an upper bound, the +1/2 slope is not reached\n" if bound else "\n")
            + f"accelerometer_noise_density: {acc:.6g}   # m/s^2/sqrt(Hz): not measured\n"
            f"accelerometer_random_walk: {acc:.6g}     # not measured\n")


def characterize(out: Path, method: str, quick: bool = False, graph: bool = False,
                 allan_seconds: float = ALLAN_SECONDS, temperature: float = 300.0,
                 drift_std: float = 0.1, overlays: Sequence[Path] = ()) -> dict[str, Any]:
    """All experiments for one estimator method (``quick``: a fifth of the lengths, three sines) over ``overlays``.

    ``quick`` keeps the bags of the first staircase run and of the Allan run only (a smoke test: the sines'
    bags alone were 2 GB, ~200 MB each at 8 Hz; FTR's runs, 100 ms longer, ~68 MB each).
    """
    setup = Setup.of(method, overlays)
    kept = f"sf_{STAIRCASE[0]:+.0f}"  # --quick's one bag of the experiments

    def runner(out: Path, setup: Setup, name: str, overrides: dict[str, Value]) -> tuple[Vector, Vector, Vector,
                                                                                        float] | None:
        return run(out, setup, name, overrides, graph=graph, keep_bag=not quick or name == kept)

    t0 = time.monotonic()
    scale = 0.2 if quick else 1.0
    length = {k: v * scale if k != "sine_periods" else v for k, v in LENGTHS.items()}
    for k in ("staircase", "zero_rate"):  # past least squares' prior (estimator.prior_time = 1)
        length[k] = max(length[k], 2.0)
    startup = LOCK_TIME.get(method, 0.0)  # time [units = ms] each run adds before its experiment
    sines = SINE_HZ[2:5] if quick else SINE_HZ
    sheet: dict[str, Any] = {"method": method, "startup_ms": startup}
    finals, peaks = [], []
    for rate in STAIRCASE:
        r = runner(out, setup, f"sf_{rate:+.0f}", {"horizon": startup + length["staircase"],
                                                    "physical.omega_z": rate})
        finals.append(np.nan if r is None else r[2][-1])
        peaks.append(np.nan if r is None else r[3])
        if r is not None and rate == max(STAIRCASE):
            t, true, output, _ = r
            sheet["startup_time_ms"] = 1e3 * settling_time(t, output - true, STARTUP_BAND * rate)
            sheet["startup_run_ms"] = 1e3 * float(t[-1])
    sheet["peak_force_n"] = float(np.max(peaks))
    if np.all(np.isfinite(finals)):
        sf = scale_factor(np.array(STAIRCASE), np.array(finals), max(abs(x) for x in STAIRCASE))
        sheet["scale_factor"] = {k: v for k, v in asdict(sf).items() if k != "residuals"}
    else:
        sheet["scale_factor"] = None
    zero = [r[2][-1] for seed in range(1, 6)
            if (r := runner(out, setup, f"zro_{seed}", {"horizon": startup + length["zero_rate"],
                                                    "physical.omega_z": 0.0, "disturbance.seed": seed,
                                                    **NOISE})) is not None]
    sheet["zero_rate_output"] = {"bias_rad_s": float(np.mean(zero)), "repeatability_rad_s": float(np.std(zero, ddof=1)),
                                 "seeds": len(zero)} if len(zero) > 1 else None
    ratios, phases = [], []
    for f in sines:
        horizon = round(max(length["sine_min"], length["sine_periods"] * 1000.0 / f), 3)  # 1 unit = 1 ms
        r = runner(out, setup, f"sine_{f:.0f}", {"horizon": startup + horizon, "rate.profile": "sine",
                                               "rate.amplitude": 5.0, "rate.frequency": f})
        if r is None:
            ratios.append(np.nan)
            phases.append(np.nan)
            continue
        t, rate_in, rate_out, _ = r
        first = int(np.searchsorted(t, startup / 1e3))
        tail = first + 6 * (len(t) - first) // 10  # the last 40 % of the experiment, past its transient
        ratio, phase = sine_response(t[tail:], rate_in[tail:], rate_out[tail:], f)
        ratios.append(ratio)
        phases.append(phase)
    sheet["bode"] = {"frequency_hz": list(sines), "amplitude_ratio": ratios, "phase_deg": phases}
    bw = bandwidth(np.array(sines), np.array(ratios), np.array(phases)) if np.all(np.isfinite(ratios)) else None
    sheet["bandwidth"] = None if bw is None else asdict(bw)
    sheet["allan"] = allan_run(out, setup, allan_seconds, temperature, drift_std)
    sheet["wall_s"] = time.monotonic() - t0
    return sheet


def _cell(value: float | None, fmt: str) -> str:
    return "—" if value is None or not np.isfinite(value) else format(value, fmt)


def _arw_cell(s: dict[str, Any]) -> str:
    a = s.get("allan")
    if not a:
        return "—"
    low, high = a["arw_interval_deg_sqrt_h"]
    return f"{a['arw_deg_sqrt_h']:.3g} ({low:.3g}–{high:.3g})"


def _interval_cell(s: dict[str, Any], key: str, interval: str) -> str:
    a = s.get("allan") or {}
    value, bounds = a.get(key), a.get(interval)
    if value is None or not np.isfinite(value):
        return "—"
    if not bounds or not all(b is not None and np.isfinite(b) for b in bounds):
        return f"{value:.3g}"
    return f"{value:.3g} ({bounds[0]:.3g}–{bounds[1]:.3g})"


def _efficiency_cell(s: dict[str, Any]) -> str:
    """The efficiency, limit / ARW, with the interval the ARW's gives it (a short run's 1.1 reads as noise)."""
    a = s.get("allan") or {}
    efficiency, interval = a.get("efficiency"), a.get("efficiency_interval")
    if efficiency is None or interval is None or not np.isfinite(efficiency):
        return "—"
    def digits(x: float) -> str:  # two decimals, or two significant digits below 0.1 (not a bare 0.00)
        return f"{x:.2f}" if x >= 0.095 else f"{x:.2g}"

    return f"{digits(efficiency)} ({digits(interval[0])}–{digits(interval[1])})"


def _pickoff_cell(s: dict[str, Any]) -> str:
    limits = (s.get("allan") or {}).get("pickoff_limits_deg_sqrt_h")
    return " / ".join(f"{n:.3g}" for _, n in limits) if limits else "—"


def _bias_cell(s: dict[str, Any]) -> str:
    a = s.get("allan") or {}
    if not a.get("flicker", True):  # no flicker floor under the minimum: an upper bound of any
        return "< " + _cell(a.get("bias_instability_deg_h"), ".3g")
    return _interval_cell(s, "bias_instability_deg_h", "bias_instability_interval_deg_h")


def _startup_cell(s: dict[str, Any]) -> str:
    t, run = s.get("startup_time_ms"), s.get("startup_run_ms")
    if t is None or not np.isfinite(t):  # null (NaN before JSON): not settled within the run
        return "—" if run is None else f"> {run:.3g}"
    return f"{t:.3g}"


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
        ("angle random walk [°/√h] (68 % interval)", _arw_cell),
        ("ARW limit [°/√h] (thermal; kalman: through its pick-off); efficiency (limit / ARW; 68 %)",
         lambda s: _cell(get(s, "allan", "limit_deg_sqrt_h") or get(s, "allan", "thermal_limit_deg_sqrt_h"), ".3g")
         + "; " + _efficiency_cell(s)),
        ("ARW limit with a pick-off of 1e-15 / 1e-14 / 1e-13 m/√Hz [°/√h]", _pickoff_cell),
        ("bias instability [°/h] (flicker floor / 0.664, else < min σ / 0.664; 68 % interval)", _bias_cell),
        ("Allan minimum [°/h] at τ [s]", lambda s: _cell(get(s, "allan", "minimum_deg_h"), ".3g") + " at "
         + _cell(get(s, "allan", "minimum_tau_s"), ".3g")),
        ("rate random walk [°/h/√h] (68 % interval)", lambda s: _interval_cell(
            s, "rate_random_walk_deg_h_sqrt_h", "rate_random_walk_interval_deg_h_sqrt_h")),
        ("start-up from rest [ms] (within 1 % of 100 rad/s for good)", _startup_cell),
        ("peak force [µN] (staircase)", lambda s: _cell(1e6 * (get(s, "peak_force_n") or np.nan), ".3g")),
        ("experiments' wall time [s]", lambda s: _cell(get(s, "wall_s"), ".0f")),
    ]
    lines = ["| figure of merit | " + " | ".join(s["method"] for s in sheets) + " |",
             "|---|" + "---|" * len(sheets)]
    lines += [f"| {name} | " + " | ".join(fn(s) for s in sheets) + " |" for name, fn in rows]
    return lines


def preset_table(sheets: dict[str, dict[str, Any]]) -> list[str]:
    """One row per device preset (name → its one-method datasheet): limit, ARW, efficiency, bias, bandwidth, force.

    The limit is the run's: thermal, or through the preset's pick-off (``limit_deg_sqrt_h``).
    """
    lines = ["| preset | method | ARW limit [°/√h] (thermal, or through the pick-off) | ARW [°/√h] (68 %) "
             "| efficiency (68 %) | bias instability [°/h] | −3 dB [Hz] | peak force [µN] |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in sheets.items():
        a = s["allan"]
        low, high = a["arw_interval_deg_sqrt_h"]
        limit = a.get("limit_deg_sqrt_h") or a["thermal_limit_deg_sqrt_h"]
        lines.append(f"| `{name}` | {s['method']} | {limit:.3g} | {a['arw_deg_sqrt_h']:.3g} "
                     f"({low:.3g}–{high:.3g}) | {_efficiency_cell(s)} | {_bias_cell(s)} "
                     f"| {s['bandwidth']['f3db_hz']:.3g} | {1e6 * s['peak_force_n']:.3g} |")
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
        if a.get("thermal_limit_deg_sqrt_h"):
            ax.loglog(taus, a["thermal_limit_deg_sqrt_h"] / 60.0 / np.sqrt(taus) * 3600, "--", color="0.3", lw=1,
                      label=f"thermal limit {a['thermal_limit_deg_sqrt_h']:.3g} °/√h" if n == 0 else None)
        if a.get("limit_deg_sqrt_h") and a["limit_deg_sqrt_h"] != a.get("thermal_limit_deg_sqrt_h"):
            ax.loglog(taus, a["limit_deg_sqrt_h"] / 60.0 / np.sqrt(taus) * 3600, "-.", color=f"C{n}", lw=1,
                      label=f"{s['method']}: limit through its pick-off {a['limit_deg_sqrt_h']:.3g} °/√h")
    ax.set_xlabel("averaging time τ [s of physical time]")
    ax.set_ylabel("Allan deviation of the rate output  [°/h]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    first = next((s["allan"] for s in sheets if s.get("allan")), None)
    what = "" if first is None else f", {first['seconds']:g} s at {first['temperature_k']:g} K" + (
        f" ± {first['drift']['temperature_std_k']:g} K" if first.get("drift") else "")
    ax.set_title(f"Allan deviation of 'imu', static{what} (dotted: the −1/2 fit)")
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


def _characterize_one(method: str, options: tuple[Any, ...]) -> dict[str, Any]:
    out, quick, graph, allan_seconds, temperature, drift_std, overlays = options
    print(f"[{method}] staircase, zero-rate output, sines, Allan run ...", file=sys.stderr, flush=True)
    sheet = characterize(out, method, quick, graph, allan_seconds, temperature, drift_std, overlays)
    print(f"    {method}: {sheet['wall_s']:.0f} s", file=sys.stderr, flush=True)
    return sheet


def run_methods(methods: Sequence[str], options: tuple[Any, ...], workers: int) -> list[dict[str, Any]]:
    """Each method's datasheet, in the order of ``methods``; on ``workers`` processes side by side if > 1.

    The methods are independent runs (their own bags, seeds and files), so the sheets are those of a serial
    run; the longest first (gradient, then least squares) keeps the two processes busy alike.
    """
    if workers <= 1:
        return [_characterize_one(m, options) for m in methods]
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
    from multiprocessing import active_children, get_context

    pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
    try:
        futures = {m: pool.submit(_characterize_one, m, options) for m in sorted(methods, key=_cost, reverse=True)}
        done, _ = wait(futures.values(), return_when=FIRST_EXCEPTION)
        failure = next((e for f in done if (e := f.exception()) is not None), None)
        if failure is not None:  # as a serial run: the first error ends it, the others are not waited for
            raise failure
        return [futures[m].result() for m in methods]
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        for child in active_children():  # a method still running after another's error (or a Ctrl-C)
            child.terminate()


def _cost(method: str) -> int:
    """The order of the methods' wall times in --quick (gradient 26 s, least squares 19, ftr 19, kalman 12)."""
    return {"gradient": 4, "least_squares": 3, "ftr": 2, "kalman": 1}.get(method, 0)


@interruptible("gyro_characterize")
def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_characterize``."""
    parser = argparse.ArgumentParser(prog="gyro_characterize", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/characterize"))
    parser.add_argument("--methods", nargs="*", choices=list(METHODS), default=list(METHODS))
    parser.add_argument("--quick", action="store_true",
                        help="a fifth of the run lengths, three sines, the bags of one staircase level and of the "
                             "Allan run only (a smoke test)")
    parser.add_argument("--graph", action="store_true", help="run the short experiments through the node graph (DDS)")
    parser.add_argument("--allan-seconds", type=float,
                        help=f"length of the Allan run [s of physical time] (default {ALLAN_SECONDS:g}; --quick: "
                             f"{QUICK_ALLAN_SECONDS:g})")
    parser.add_argument("--config", type=Path, nargs="*", default=[],
                        help="parameter files over the default configuration, e.g. a device preset of config/gyros/ "
                             "(what they set of a method's overrides, e.g. correction.gamma, stays theirs)")
    parser.add_argument("--workers", type=int, default=None,
                        help="methods run side by side in this many processes (default: one a core, at most 2; "
                             "--graph: 1)")
    parser.add_argument("--temperature", type=float, default=300.0, help="the Allan run's temperature [K]")
    parser.add_argument("--drift-std", type=float, default=0.1,
                        help="the Allan run's temperature wander [K] (drift.temperature_std; its drift.time_constant "
                             "and drift.coefficients from the configuration); 0 = off")
    args = parser.parse_args(argv)
    if args.allan_seconds is None:
        args.allan_seconds = QUICK_ALLAN_SECONDS if args.quick else ALLAN_SECONDS
    if args.workers is not None and args.workers < 1:  # before --out is made (0 was taken as the default)
        return error("gyro_characterize", f"--workers {args.workers}: allowed: >= 1", ExitCode.BAD_INPUT)
    default = min(2, usable_cores())
    workers = 1 if args.graph else min(args.workers if args.workers is not None else default, len(args.methods))
    try:
        for path in args.config:
            read_parameter_file(path)
        for method in args.methods:  # every option checked before the first experiment (it was after 193 s)
            allan_config(Setup.of(method, args.config), args.allan_seconds, args.temperature, args.drift_std)
        output_dir(args.out)
    except (OutputError, ParameterError) as exc:
        return error("gyro_characterize", exc, ExitCode.BAD_INPUT)
    options = (args.out, args.quick, args.graph, args.allan_seconds, args.temperature, args.drift_std,
               tuple(args.config))
    try:
        sheets = run_methods(args.methods, options, workers)
    except (ParameterError, OutputError) as exc:
        return error("gyro_characterize", exc, ExitCode.BAD_INPUT)
    except OSError as exc:
        return error("gyro_characterize", f"{exc.filename or args.out}: {exc.strerror or exc}", ExitCode.FAILURE)
    table = datasheet_table(sheets)
    (args.out / "datasheet.json").write_text(json_text(sheets))
    what = "the default configuration" + "".join(f" + {p.name}" for p in args.config)
    (args.out / "datasheet.md").write_text(f"# gyro_loop — datasheet of {what}\n\n"
                                           + "\n".join(table) + "\n\n![Allan](allan.png)\n\n![Bode](bode.png)\n")
    plot_allan(sheets, args.out / "allan.png")
    plot_bode(sheets, args.out / "bode.png")
    print("\n".join(table))
    kalibr = ", ".join(f"imu_{m}.yaml" for m in args.methods)
    print(f"\nwrote {args.out}/datasheet.md, datasheet.json, allan.png, bode.png, {kalibr}")
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())
