"""gyro_simulate: the closed loop without ROS, on the compiled core, for numbers fast.

Runs the same kernels as the node graph (and equals it bit for bit). Up to ``RECORD_LIMIT``
steps the whole run is kept and the metrics table is ``gyro_run``'s; longer runs are reduced
while they run (running metrics; memory O(1) in the horizon). ``--rate-out`` writes the rate
output once per ``--rate-interval`` of physical time (what 'imu' publishes: least squares' output
over its memory ``estimator.output_time``, the gradient law's Ω̂_z averaged over the interval),
the input of an Allan deviation.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.rate_output import published_variance
from gyro_sim.bag.paths import check_bag_path
from gyro_sim.bag.simulated import write_bag
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import ParameterError, as_float, read_regular_text
from gyro_sim.core.rate_profile import RateProfile, first_period
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.batch import METRICS, summarize_members
from gyro_sim.loop.bound import format_pickoff_limits, limit_name, pickoff_limits, run_arw_limit
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.loop.metrics import format_summary, summarize
from gyro_sim.tools.cli import OutputError, default_config, error, output_file
from gyro_sim.tools.figures_of_merit import WHITE_FROM_MEMORIES, allan_start_s, efficiency_interval, output_allan

RECORD_LIMIT = 1_000_000
"""Runs of at most this many steps are kept whole for the full metrics table (x, u, θ: 120 bytes a step; with
``--bag`` also the 1σ and the rate output: 208)."""
PROGRESS_EVERY = 5.0
"""Seconds between progress lines on stderr."""
LONG_RUN_STEPS = 10**9
"""Runs of more steps say so at their start (~1 min for the gradient law, ~15 min for least squares)."""
LONG_CHUNK = 65_536
"""Steps per compiled call, recorded or streamed."""


class RateWriter:
    """Writes the rate output per interval as CSV rows ``t_s,omega_hat_rad_s,variance_rad2_s2``: what 'imu' carries.

    t_s is the time of the interval's last state, as the stamp of the 'imu' message; the variance is
    ``published_variance``'s (the output's 1σ², or ``imu.rate_variance`` for an estimator without one).
    """

    def __init__(self, out: TextIO, interval_s: float, omega0: float, period_s: float, stated: float) -> None:
        self._out, self._interval, self._omega0, self._period = out, interval_s, omega0, period_s
        self._stated = stated
        self.written = 0
        """Rows written so far."""
        out.write("t_s,omega_hat_rad_s,variance_rad2_s2\n")

        self.kept: list[float] = []
        """Every mean [rad/s] (8 bytes each: 8 MB for 10⁹ steps at 1 kHz), for the Allan deviation."""

    def write(self, samples: NDArray[np.float64]) -> None:
        """Append the next intervals' samples (rate and 1σ, non-dimensional; shape (n, 2))."""
        self.kept.extend((samples[:, 0] * self._omega0).tolist())
        for m, sd in samples:
            variance = published_variance(float(sd), self._omega0, self._stated)
            self._out.write(f"{(self.written + 1) * self._interval - self._period:.9g},{m * self._omega0:.17g},"
                            f"{variance:.17g}\n")
            self.written += 1


def mean_steps(cfg: LoopConfig, interval_s: float) -> int:
    """Control periods in ``interval_s`` seconds of physical time (a whole number >= 1, else ParameterError)."""
    run_s = cfg.steps * cfg.dt / cfg.physical.omega0
    if not 0.0 < interval_s <= run_s:
        raise ParameterError(f"--rate-interval {interval_s:g} s: allowed: > 0 and at most the run's "
                             f"{run_s:g} s of physical time")
    steps = interval_s * cfg.physical.omega0 / cfg.dt
    n = round(steps)
    if n < 1 or abs(steps - n) > 1e-6 * steps:
        raise ParameterError(f"--rate-interval {interval_s:g} s is not a whole number of control periods "
                             f"(dt = {cfg.dt:g} / omega0 = {cfg.dt / cfg.physical.omega0:g} s)")
    return n


MAX_RATE_IN_BYTES = 256 << 20
"""The largest --rate-in file (256 MiB: ~6 million samples)."""


def rate_samples(path: Path, cfg: LoopConfig) -> RateProfile:
    """The true rate of ``cfg`` from the samples of a CSV file ``t_s,omega_z_rad_s`` (a header line allowed).

    Each sample acts from the first control period at or after t_s (0 before the run) until the next, as
    gyro_node applies a robot's samples and the plant ``rate.profile: topic``'s; ``physical.omega_z`` before
    the first. The times must not decrease.

    Raises:
        ParameterError: one line naming the file (and the line) and what is wrong.
    """
    lines = read_regular_text(path, f"--rate-in {path}", "the rate file", MAX_RATE_IN_BYTES).splitlines()
    omega0 = cfg.physical.omega0
    first = 1 if lines and lines[0][:1] not in "+-.0123456789" else 0  # a header line
    stamps: list[int] = []
    rates: list[float] = []
    for number, line in enumerate(lines[first:], start=first + 1):
        if not line.strip():
            continue
        try:
            t_text, rate_text = line.split(",")[:2]
            t_s, rate = float(t_text), float(rate_text)
        except ValueError:
            raise ParameterError(f"--rate-in {path}: line {number} is not 't_s,omega_z_rad_s': {line[:80]!r}") from None
        if not (math.isfinite(t_s) and math.isfinite(rate)) or abs(t_s) > 1e9:
            raise ParameterError(f"--rate-in {path}: line {number}: {line[:80]!r}; allowed: finite numbers, "
                                 "|t_s| <= 1e9")
        stamp = round(t_s * 1e9)
        if stamps and stamp < stamps[-1]:
            raise ParameterError(f"--rate-in {path}: line {number}: t_s = {t_s:g} is before the line above; "
                                 "allowed: times that do not decrease")
        stamps.append(stamp)
        rates.append(rate / omega0)
    firsts = np.array([first_period(t, cfg.dt_ns) for t in stamps], dtype=np.int64)
    return RateProfile("topic", offset=cfg.physical.omega_z / omega0, samples=(firsts, np.array(rates)), dt=cfg.dt)


def format_running(metrics: dict[str, NDArray[np.float64]]) -> str:
    """The running metrics of a long run, one line each."""
    return "\n".join(f"{name:24s} {float(metrics[name][0]):14.6g}   {METRICS[name]}" for name in METRICS)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_simulate``."""
    parser = argparse.ArgumentParser(prog="gyro_simulate", description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="*", type=Path, help="parameter YAML files (default: config/abc.yaml)")
    parser.add_argument("--horizon", type=float, help="override the run length (non-dimensional time)")
    parser.add_argument("--bag", type=Path, help="also write the run to this bag directory (as the graph's recorder)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--rate-out", type=Path, help="write the rate output once per --rate-interval (CSV)")
    parser.add_argument("--rate-interval", type=float, default=1e-3,
                        help="averaging interval of --rate-out [s of physical time] (default 1e-3)")
    parser.add_argument("--rate-in", type=Path,
                        help="the true rate from samples: CSV t_s,omega_z_rad_s, each held from the first period at "
                             "or after t_s (as gyro_node applies a robot's)")
    parser.add_argument("--force", action="store_true", help="replace an existing --rate-out file")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    files = args.config or [default_config()]
    overrides = {} if args.horizon is None else {"horizon": args.horizon}
    try:
        cfg = LoopConfig.from_files(*files, overrides=overrides)
        if args.rate_in is not None:
            cfg = dataclasses.replace(cfg, rate=rate_samples(args.rate_in, cfg))
        every = mean_steps(cfg, args.rate_interval) if args.rate_out else 0
        if args.bag is not None:
            check_bag_path(args.bag, "--bag")
            if cfg.steps > RECORD_LIMIT:
                raise ParameterError(f"--bag keeps the whole run: at most {RECORD_LIMIT} steps, not {cfg.steps}")
        if args.rate_out is not None:
            output_file(args.rate_out, "--rate-out", files, args.force, args.bag)
        out = args.rate_out.open("w") if args.rate_out else None
    except (ParameterError, OutputError) as exc:
        return error("gyro_simulate", exc, ExitCode.BAD_INPUT)
    except OSError as exc:
        return error("gyro_simulate", f"cannot write --rate-out {args.rate_out}: {exc.strerror or exc}",
                     ExitCode.BAD_INPUT)
    members = Members([cfg])
    record = cfg.steps <= RECORD_LIMIT
    writer = (RateWriter(out, args.rate_interval, cfg.physical.omega0, cfg.dt / cfg.physical.omega0,
                         as_float(cfg.values["imu.rate_variance"])) if out is not None else None)
    start = last = time.perf_counter()

    def on_chunk(done: int, samples: NDArray[np.float64]) -> None:
        nonlocal last
        if writer is not None:
            diverged = int(members.metric("diverged_at")[0])
            kept = samples[0] if diverged < 0 else samples[0, :max(diverged // every - writer.written, 0)]
            writer.write(kept)  # the intervals that end before a divergence (the graph stops there)
        now = time.perf_counter()
        if not args.quiet and now - last >= PROGRESS_EVERY:
            rate = done / (now - start)
            print(f"  step {done:>12d}/{cfg.steps} ({100 * done / cfg.steps:5.1f} %)  {rate:12,.0f} steps/s  "
                  f"ETA {(cfg.steps - done) / rate:7.0f} s", file=sys.stderr, flush=True)
            last = now

    try:
        try:
            if not args.quiet and cfg.steps > LONG_RUN_STEPS:  # a 10^12-step run started without a word
                print(f"gyro_simulate: {cfg.steps:,} steps ({cfg.steps * cfg.dt / cfg.physical.omega0:g} s of physical "
                      f"time, dt = {cfg.dt:g}): a long run; a progress line with its ETA every {PROGRESS_EVERY:g} s, "
                      "Ctrl-C ends it", file=sys.stderr, flush=True)  # in the try: a Ctrl-C right after it is caught
            members.run(record=record, chunk=LONG_CHUNK, mean_every=every, on_chunk=on_chunk,
                        prefetch=True, until_diverged=True,
                        output_every=cfg.imu_periods if args.bag else 0,  # what the bag's imu keeps
                        uncertainty=args.bag is not None)
        finally:
            if out is not None:
                out.close()
    except KeyboardInterrupt:
        print(f"gyro_simulate: interrupted at step {members.k} of {cfg.steps}", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, /dev/full: the rows written so far stay
        return error("gyro_simulate", f"cannot write --rate-out {args.rate_out}: {exc.strerror or exc}",
                     ExitCode.FAILURE)
    diverged = members.divergence()
    if diverged:
        return error("gyro_simulate", diverged + ("; no bag written" if args.bag else ""),
                     ExitCode.FAILURE)
    wall = time.perf_counter() - start
    print(f"closed loop on the compiled core ({cfg.law.name}, {cfg.estimator_method if cfg.law.adaptive else 'no'} "
          f"estimator): {cfg.steps} steps in {wall:.3f} s = {cfg.steps / wall:,.0f} steps/s "
          f"({cfg.steps * cfg.dt / cfg.physical.omega0:g} s of physical time)")
    if record:
        traj = members.trajectories()[0]
        print(format_summary(summarize(traj, cfg)))
        if args.bag is not None:
            try:
                run = write_bag(args.bag, cfg, traj, args.storage)
            except OSError as exc:  # a full disk: its complete chunks stay, as a killed recorder's do
                return error("gyro_simulate", f"cannot write --bag {args.bag}: {exc.strerror or exc} (what was "
                             f"written is unfinished: `gyro_analyze {args.bag}` recovers it)", ExitCode.FAILURE)
            print(f"bag: {args.bag} (run '{run}')")
    else:
        print(format_running(summarize_members(members)))
    if args.rate_out:
        print(f"rate: {args.rate_out} ({math.floor(cfg.steps / every)} means over {args.rate_interval:g} s)")
    for what, name, on in (("position ADC", "position_clipped", cfg.readout is not None and cfg.readout.bits > 0),
                           ("force DAC", "force_clipped", cfg.actuator is not None and cfg.actuator.bits > 0)):
        if on:
            clipped = int(members.metric(name)[0])
            print(f"{what}: {clipped} of {cfg.steps} periods clipped" + (" (raise its full scale)" if clipped else ""),
                  file=sys.stderr if clipped else sys.stdout)
    if args.rate_out or not record:  # a recorded run's table has the limit already
        print(format_limit(cfg, writer.kept if writer is not None else [], args.rate_interval))
    return ExitCode.OK


def format_limit(cfg: LoopConfig, means: list[float], interval_s: float) -> str:
    """The run's ARW limit and, from the rate means, the measured ARW and the efficiency (limit / measured).

    Without a pick-off a second line states the limit with one (``pickoff_limits``): the loop reads the exact state.
    """
    limit = run_arw_limit(cfg)
    if limit is None:
        return "thermal ARW limit: none (noise.temperature = 0)"
    text = f"{limit_name(cfg)}: {limit:.3g} rad/√s = {limit * DEG_PER_ROOT_HOUR:.3g} °/√h"
    pickoff = "" if cfg.readout is not None else "\n" + format_pickoff_limits(pickoff_limits(cfg))
    memory_s = as_float(cfg.values["estimator.output_time"]) / cfg.physical.omega0
    start_s = allan_start_s(cfg)
    if (len(means) * interval_s - start_s) < 20.0 * WHITE_FROM_MEMORIES * memory_s:
        return text + f" (--rate-out over >= {start_s + 20 * WHITE_FROM_MEMORIES * memory_s:g} s of physical time " \
                      "also measures the ARW)" + pickoff
    result = output_allan(np.array(means), 1.0 / interval_s, cfg)
    measured = result.arw_deg_sqrt_h / DEG_PER_ROOT_HOUR
    low, high = efficiency_interval(limit * DEG_PER_ROOT_HOUR, result.arw_interval_deg_sqrt_h)
    return text + (f"; measured {measured:.3g} rad/√s = {result.arw_deg_sqrt_h:.3g} °/√h (Allan from t = "
                   f"{start_s:g} s, the start-up left out; τ >= {WHITE_FROM_MEMORIES * memory_s:g} s): efficiency "
                   f"{limit / measured:.2f} (68 %: {low:.2f}–{high:.2f})") + pickoff

if __name__ == "__main__":
    raise SystemExit(main())
