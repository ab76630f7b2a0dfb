"""gyro_run: one closed-loop run through the node graph, with its metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gyro_sim.metrics import format_summary, summarize
from gyro_sim.parameters import ParameterError


def default_config(name: str = "abc.yaml") -> Path:
    """An installed ``config/`` file of the gyro_loop package.

    Found via ament_index; without AMENT_PREFIX_PATH, in this interpreter's prefix
    (where `make` installs the package).
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("gyro_loop"))
    except (OSError, LookupError):
        share = Path(sys.prefix) / "share" / "gyro_loop"
    return share / "config" / name


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_run``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("config", nargs="*", type=Path, help="parameter YAML files (default: config/abc.yaml)")
    parser.add_argument("--horizon", type=float, help="override the run length (non-dimensional time)")
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--bag", type=Path, help="also record the run to this bag directory")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    args = parser.parse_args(argv)

    from gyro_sim.loop_nodes import GraphError, run_graph

    files = args.config or [default_config()]
    overrides = {} if args.horizon is None else {"horizon": args.horizon}

    def progress(done: int, steps: int, rate: float) -> None:
        print(f"  step {done:>8d}/{steps}  {rate:8.0f} steps/s", file=sys.stderr, flush=True)

    try:
        run = run_graph(files, overrides=overrides, bag=args.bag, storage=args.storage,
                        executor=args.executor, progress=progress)
    except (ParameterError, GraphError) as exc:
        print(f"gyro_run: error: {exc}", file=sys.stderr)
        return 1
    from gyro_sim.config import LoopConfig

    cfg = LoopConfig.from_files(*files, overrides=overrides)
    print(f"ABC run through the graph ({cfg.law.name}): {cfg.steps} steps of dt = {cfg.dt:g} in "
          f"{run.wall_time:.2f} s = {run.steps_per_second:.0f} steps/s ({args.executor} executor)")
    print(format_summary(summarize(run.trajectory, cfg)))
    if args.bag:
        print(f"bag: {args.bag}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
