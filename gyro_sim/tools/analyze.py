"""gyro_analyze: metrics and figures of a recorded run, from the bag alone (no rclpy).

Reports the tracking error, the control effort and the estimates against the
plant's true values; with ``--out`` also writes metrics.json and the figures. A bag
whose recorder did not finish (killed, disk full) is first recovered into BAG.recovered.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from gyro_sim.bag.reader import BagError, load_run
from gyro_sim.bag.recover import recover, unfinished
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.loop.metrics import format_summary, summarize
from gyro_sim.tools.cli import error
from gyro_sim.tools.plots import plot_control, plot_estimates, plot_tracking


def analyze(path: str | Path, out: str | Path | None = None, compare: str | Path | None = None) -> dict[str, Any]:
    """Metrics of a bag; with ``out``, also write ``metrics.json`` and three PNG figures.

    With ``compare`` (another bag of the same reference, e.g. a re-estimation),
    also ``estimates_compare.png`` with both estimate trajectories.

    Returns:
        ``metrics.summarize`` of the recorded trajectory, plus ``bag`` facts.
    """
    run = load_run(path)
    metrics = summarize(run.trajectory, run.cfg)
    metrics["bag"] = {"path": str(run.path), "counts": run.counts, "complete": run.complete,
                      "law": run.cfg.law.name}
    if out is not None:
        import matplotlib.pyplot as plt

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        figs: dict[str, Figure] = {"tracking_error.png": plot_tracking(run.trajectory, run.cfg),
                "control.png": plot_control(run.trajectory)}
        if run.trajectory.estimates is not None:
            figs["estimates.png"] = plot_estimates(run.trajectory, run.cfg)
            if compare is not None:
                other = load_run(compare)
                figs["estimates_compare.png"] = plot_estimates(
                    run.trajectory, run.cfg, f"Estimates: {Path(path).name} vs {Path(compare).name}",
                    compare=other.trajectory, labels=(Path(path).name, Path(compare).name))
        for name, fig in figs.items():
            fig.savefig(out / name, dpi=110)
            plt.close(fig)
    return metrics


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_analyze``."""
    parser = argparse.ArgumentParser(prog="gyro_analyze", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory (mcap or sqlite3)")
    parser.add_argument("--out", type=Path, help="directory for metrics.json and the figures")
    parser.add_argument("--compare", type=Path, help="another bag whose estimates to draw beside (needs --out)")
    args = parser.parse_args(argv)
    try:
        if unfinished(args.bag):  # the recorder died: read what it flushed, as `ros2 bag reindex` would
            done = args.bag.with_name(args.bag.name + ".recovered")
            if (done / "metadata.yaml").exists():
                print(f"{args.bag} was not finished by its recorder; analysing the earlier recovery {done}",
                      file=sys.stderr)
            else:
                print(recover(args.bag, done).describe(), file=sys.stderr)
            args.bag = done
        metrics = analyze(args.bag, args.out, args.compare)
    except BagError as exc:
        return error("gyro_analyze", exc, ExitCode.BAD_INPUT)
    bag = metrics["bag"]
    status = "complete" if bag["complete"] else "INCOMPLETE (the run was stopped)"
    print(f"{bag['path']}: law '{bag['law']}', {metrics['steps']} steps, {status}; messages per topic {bag['counts']}")
    print(format_summary(metrics))
    if args.out:
        print(f"wrote {args.out}/metrics.json and figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
