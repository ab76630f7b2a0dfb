"""gyro_analyze: metrics and figures of a recorded run, from the bag alone (no rclpy).

Reports the tracking error, the control effort and the estimates against the
plant's true values; with ``--out`` also writes metrics.json and the figures. A bag
whose recorder did not finish (killed, disk full) is first recovered into BAG.recovered.
"""

from __future__ import annotations

import argparse
import errno
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from gyro_controller.laws import LawCode
from gyro_sim.bag.imu import imu_only, read_imu
from gyro_sim.bag.paths import has_storage, within
from gyro_sim.bag.reader import AlteredBag, BagError, RecordedRun, UnreadableBag, load_run
from gyro_sim.bag.recover import recover, unfinished
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.loop.metrics import RunMetrics, format_summary, summarize
from gyro_sim.tools.cli import OutputError, error, interruptible, json_text, output_dir
from gyro_sim.tools.imu_report import imu_report
from gyro_sim.tools.plots import plot_control, plot_drive, plot_estimates, plot_tracking


@dataclass(frozen=True)
class BagFacts:
    """What the bag says of itself: messages per topic, complete or not, the run's steps and law.

    ``set_aside``: per topic, messages received while it had a second publisher (not analysed).
    ``verified``: the messages match the bag's checksums (True), do not (False: altered), or it has none
    (None); ``integrity`` says so in words.
    """

    path: str
    counts: dict[str, int]
    complete: bool
    steps: int
    law: str
    set_aside: dict[str, int]
    verified: bool | None = None
    integrity: str = "unverified"
    unused_documents: tuple[str, ...] = ()
    """run_parameters documents not of the loop's nodes (the analysis does not use them), ``node (why)``."""


@dataclass(frozen=True)
class PickOffView:
    """Behind a pick-off, how far what the loop saw was from the truth: RMS over the run, x and y [q0, q0·ω0].

    The metrics are of the true state (``state``); the loop saw the pick-off's y (``measured_position``: its noise,
    delays and ADC) and the law read the Kalman filter's q̂, q̇̂ (``observed_state``).
    """

    measured_error: tuple[float, float]
    """RMS of y − q."""
    position_error: tuple[float, float]
    """RMS of q̂ − q."""
    velocity_error: tuple[float, float]
    """RMS of q̇̂ − q̇."""

    def describe(self) -> str:
        """Two lines: what the metrics are of, and the three RMS errors (q0 = 1 µm: × 1000 for nm)."""
        def pair(v: tuple[float, float]) -> str:
            return f"{v[0]:.3g} / {v[1]:.3g}"

        return ("behind a pick-off: the metrics above are of the true state ('state'); the loop saw 'measured_position'"
                ", the Kalman filter made 'observed_state' of it (what the law reads; a re-estimation's, no law's)\n"
                f"  RMS x / y: y − q {pair(self.measured_error)}, q^ − q {pair(self.position_error)} (q0), "
                f"dq^ − dq {pair(self.velocity_error)} (q0·ω0)")


def pick_off_view(run: RecordedRun) -> PickOffView | None:
    """``PickOffView`` of a recorded run (None: the loop read the exact state, or the bag has not what it saw)."""
    if run.seen is None:
        return None
    x = run.trajectory.state

    def rms(a: np.ndarray) -> tuple[float, float]:
        r = np.sqrt(np.mean(a * a, axis=0))
        return float(r[0]), float(r[1])

    return PickOffView(rms(run.seen.measured - x[:, :2]), rms(run.seen.observed[:, :2] - x[:, :2]),
                       rms(run.seen.observed[:, 2:] - x[:, 2:]))


@dataclass(frozen=True)
class Analysis:
    """A bag's metrics, its facts, its run-time parameter changes (with their ``time``) and stops.

    ``not_finite``: the first step whose state or estimates are not finite (None: every one is).
    """

    metrics: RunMetrics
    bag: BagFacts
    parameter_changes: list[dict[str, Any]]
    stops: list[dict[str, Any]]
    not_finite: int | None = None
    pick_off: PickOffView | None = None

    def to_dict(self) -> dict[str, Any]:
        """``metrics.json``: the metrics, then the bag's facts, its changes, stops, and ``pick_off`` (or null)."""
        return self.metrics.to_dict() | {"bag": vars(self.bag), "parameter_changes": self.parameter_changes,
                                         "stops": self.stops, "not_finite_from_step": self.not_finite,
                                         "pick_off": None if self.pick_off is None else vars(self.pick_off)}


def analyze(path: str | Path, out: str | Path | None = None, compare: str | Path | None = None) -> Analysis:
    """Metrics of a bag; with ``out``, also write ``metrics.json`` and three PNG figures.

    With ``compare`` (another bag of the same reference, e.g. a re-estimation),
    also ``estimates_compare.png`` with both estimate trajectories.
    """
    run = load_run(path)
    traj = run.trajectory
    finite = np.isfinite(traj.state).all(axis=1)
    if traj.estimates is not None:
        finite &= np.isfinite(traj.estimates).all(axis=1)
    bad = np.flatnonzero(~finite)
    not_finite = int(round(traj.time[bad[0]] / run.cfg.dt)) if bad.size else None
    analysis = Analysis(summarize(run.trajectory, run.cfg),
                        BagFacts(str(run.path), run.counts, run.complete, run.cfg.steps, run.cfg.law.name,
                                 run.set_aside, run.verified, run.integrity, tuple(run.unused_documents)),
                        [c | {"time": c["step"] * run.cfg.dt} for c in run.changes], run.stops, not_finite,
                        pick_off_view(run))
    if out is not None:
        import matplotlib.pyplot as plt

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json_text(analysis.to_dict(), indent=2))
        figs: dict[str, Figure] = {"tracking_error.png": plot_tracking(run.trajectory, run.cfg),
                "control.png": plot_control(run.trajectory)}
        if run.cfg.law.code == LawCode.FTR:
            figs["drive.png"] = plot_drive(run.trajectory, run.cfg)
        if run.trajectory.estimates is not None:
            figs["estimates.png"] = plot_estimates(run.trajectory, run.cfg)
            if compare is not None:
                other = load_run(compare)
                figs["estimates_compare.png"] = plot_estimates(
                    run.trajectory, run.cfg, f"Estimates: {Path(path).name} vs {Path(compare).name}",
                    compare=other.trajectory, labels=(Path(path).name, Path(compare).name))
        for name, fig in figs.items():
            for ax in fig.axes:  # where a run-time parameter change took effect
                for c in analysis.parameter_changes:
                    ax.axvline(c["time"], color="0.3", ls="--", lw=0.8)
            if analysis.parameter_changes:
                fig.text(0.01, 0.005, "dashed: run-time parameter changes ("
                         + "; ".join(f"t = {c['time']:g}: " + ", ".join(f"{k} = {v}" for k, v in c["changes"].items())
                                     for c in analysis.parameter_changes) + ")", fontsize=7)
            fig.savefig(out / name, dpi=110)
            plt.close(fig)
    return analysis


def analyze_imu(bag: Path, out: Path | None) -> int:
    """Print the report of a bag of the 'imu' stream alone; with ``out``, metrics.json and allan.png."""
    record = read_imu(bag)
    text, metrics = imu_report(record, None if out is None else out / "allan.png")
    print(f"{bag}: the 'imu' stream alone (no loop state)")
    print(text)
    if out is not None:
        (out / "metrics.json").write_text(json_text(metrics, indent=2))
        print(f"wrote {out}/metrics.json" + (" and allan.png" if (out / "allan.png").exists() else ""))
    return 0


def compare_table(a: RunMetrics, b: RunMetrics, name_a: str, name_b: str) -> str:
    """The two runs' main metrics side by side, with their ratio (a / b)."""
    rows: list[tuple[str, float, float]] = []
    for label, pa, pb in (("RMS e1", a.rms_e1, b.rms_e1),
                          ("RMS e1, last quarter", a.rms_e1_last_quarter, b.rms_e1_last_quarter),
                          ("max |e1|, last quarter", a.max_e1_last_quarter, b.max_e1_last_quarter),
                          ("peak |u|", a.peak_u, b.peak_u)):
        rows += [(f"{label} {axis}", pa[i], pb[i]) for i, axis in enumerate("xy")]
    if a.estimates is not None and b.estimates is not None:
        wa, wb = a.estimates.omega_z, b.estimates.omega_z
        rows.append(("Ω̂ at the end [rad/s]", wa.estimate_rad_s, wb.estimate_rad_s))
        rows.append(("|Ω̂ error| [rad/s]", abs(wa.error_rad_s), abs(wb.error_rad_s)))
        rows.append(("Ω̂ settling time", wa.settling_time, wb.settling_time))
    width = max(12, len(name_a), len(name_b))
    lines = [f"{'comparison':28s} {name_a:>{width}s} {name_b:>{width}s} {'ratio':>9s}"]
    for label, x, y in rows:
        ratio = x / y if y not in (0.0,) and np.isfinite(x) and np.isfinite(y) else float("nan")
        lines.append(f"{label:28s} {x:{width}.5g} {y:{width}.5g} {ratio:9.4g}")
    return "\n".join(lines)


def recovered(bag: Path, why: str) -> Path:
    """The recovery of ``bag`` (BAG.recovered beside it, or an earlier one there), said on stderr.

    With no room beside the bag (a full disk, a read-only medium) the recovery goes to a new
    temporary directory, and the line says where.
    """
    done = bag.with_name(bag.name + ".recovered")
    if (done / "metadata.yaml").exists():
        print(f"{bag} {why}; analysing the earlier recovery {done}", file=sys.stderr)
        return done
    try:
        print(recover(bag, done).describe(why), file=sys.stderr)
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EACCES):
            raise
        elsewhere = Path(tempfile.mkdtemp(prefix="gyro_analyze-")) / done.name
        print(recover(bag, elsewhere).describe(why) + f" (no room beside the bag: {exc.strerror}; it stays "
              "there, remove it when done)", file=sys.stderr)
        return elsewhere
    return done


@interruptible("gyro_analyze")
def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_analyze``."""
    parser = argparse.ArgumentParser(prog="gyro_analyze", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory (mcap or sqlite3)")
    parser.add_argument("--out", type=Path, help="directory for metrics.json and the figures")
    parser.add_argument("--compare", type=Path,
                        help="another bag: a side-by-side metrics table (and, with --out, its estimates drawn beside)")
    args = parser.parse_args(argv)
    try:
        if args.out is not None:
            for bag in (args.bag, args.compare):
                if bag is not None and within(args.out, bag):
                    raise OutputError(f"--out {args.out} is the bag {bag} or lies in it: the figures and metrics.json "
                                      "would be written into the bag; choose a directory outside it")
            output_dir(args.out)
        if unfinished(args.bag):  # the recorder died: read what it flushed, as `ros2 bag reindex` would
            args.bag = recovered(args.bag, "was not finished by its recorder")
        try:
            if imu_only(args.bag):  # gyro_node's gyro.bag, gyro_characterize's Allan run
                return analyze_imu(args.bag, args.out)
            analysis = analyze(args.bag, args.out, args.compare)
        except UnreadableBag as exc:  # garbage metadata.yaml, a truncated mcap: what its storage file holds
            if not has_storage(args.bag) or args.bag.name.endswith(".recovered"):
                raise
            args.bag = recovered(args.bag, f"cannot be read as a whole ({str(exc).removeprefix(f'{args.bag}: ')})")
            if imu_only(args.bag):
                return analyze_imu(args.bag, args.out)
            analysis = analyze(args.bag, args.out, args.compare)
    except AlteredBag as exc:  # as a bag whose checksums fail: the bytes are not the run's
        return error("gyro_analyze", exc, ExitCode.FAILURE)
    except (BagError, OutputError) as exc:
        return error("gyro_analyze", exc, ExitCode.BAD_INPUT)
    except OSError as exc:  # a full disk or a vanished directory while writing the recovery or the figures
        return error("gyro_analyze", f"{exc.filename or args.bag}: {exc.strerror or exc}", ExitCode.FAILURE)
    metrics, bag = analysis.metrics, analysis.bag
    first, last = metrics.first_step, metrics.first_step + metrics.steps - 1
    status = ("complete" if bag.complete else
              f"PARTIAL: steps {first} to {last} of 0 to {bag.steps - 1} (the recorder joined late or lost "
              "messages)" if first else "INCOMPLETE (the run was stopped)")
    print(f"{bag.path}: law '{bag.law}', {metrics.steps} steps, {status}; messages per topic {bag.counts}")
    print(f"integrity: {bag.integrity}")
    if bag.unused_documents:
        print(f"run_parameters not used (only the loop's nodes give the run's parameters): "
              f"{'; '.join(bag.unused_documents)}")
    for stop in analysis.stops:
        print(f"STOPPED before the end by {stop['node']}: {stop['why']}")
    if bag.set_aside:
        aside = ", ".join(f"{n} on '{t}'" for t, n in bag.set_aside.items())
        print(f"set aside, not analysed: {aside} (received while the topic had a second publisher; "
              "see the README, 'Foreign nodes')")
    print(format_summary(metrics))
    if analysis.pick_off is not None:
        print(analysis.pick_off.describe())
    if analysis.parameter_changes:
        print("\nrun-time parameter changes (the recorded parameters are those at the start):")
        if analysis.stops:
            print("  (the run was stopped, see above: a change may be one that the node named did not send)")
        for c in analysis.parameter_changes:
            changes = ", ".join(f"{k} = {v!r}" for k, v in c["changes"].items())
            print(f"  step {c['step']} (t = {c['time']:g}): {c['node']}: {changes}")
    if args.compare:
        try:
            other = analyze(args.compare)
        except BagError as exc:
            return error("gyro_analyze", exc, ExitCode.BAD_INPUT)
        print()
        print(compare_table(metrics, other.metrics, args.bag.name, args.compare.name))
    if args.out:
        print(f"wrote {args.out}/metrics.json and figures")
    if analysis.not_finite is not None:  # a graph stops there; a bag that goes on holds a diverged run
        return error("gyro_analyze", f"{bag.path}: DIVERGED: the state or the estimates are not finite from step "
                     f"{analysis.not_finite} on; the metrics above are of a diverged run", ExitCode.FAILURE)
    if bag.verified is False:  # the figures above are of messages that are not those recorded
        return error("gyro_analyze", f"{bag.path}: {bag.integrity}", ExitCode.FAILURE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
