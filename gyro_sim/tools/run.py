"""gyro_run: one closed-loop run through the node graph, with its metrics."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import ParameterError
from gyro_sim.graph import GraphError, run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.metrics import format_summary, summarize
from gyro_sim.ros.runtime import EXECUTORS, STOP_REQUESTED, request_stop
from gyro_sim.tools.cli import default_config, error
from gyro_sim.tools.simulate import RECORD_LIMIT


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_run``."""
    parser = argparse.ArgumentParser(prog="gyro_run", description=__doc__)
    parser.add_argument("config", nargs="*", type=Path, help="parameter YAML files (default: config/abc.yaml)")
    parser.add_argument("--horizon", type=float, help="override the run length (non-dimensional time)")
    parser.add_argument("--executor", choices=EXECUTORS, default="events")
    parser.add_argument("--bag", type=Path, help="also record the run to this bag directory")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    args = parser.parse_args(argv)
    files = args.config or [default_config()]
    overrides = {} if args.horizon is None else {"horizon": args.horizon}

    def progress(done: int, steps: int, rate: float) -> None:
        eta = f"ETA {(steps - done) / rate:6.0f} s" if rate > 0 else "waiting for the peers"
        print(f"  step {done:>8d}/{steps} ({100 * done / steps:5.1f} %)  {rate:8.0f} steps/s  {eta}", file=sys.stderr,
              flush=True)

    try:
        cfg = LoopConfig.from_files(*files, overrides=overrides)
    except ParameterError as exc:
        return error("gyro_run", exc, ExitCode.BAD_INPUT)
    if cfg.steps > RECORD_LIMIT:
        return error("gyro_run", f"{cfg.steps} steps: this process keeps the whole run for its metrics (~200 bytes "
                     f"a step), at most {RECORD_LIMIT}; run the nodes as processes with a recorder (flat memory) "
                     "or gyro_simulate (the same loop, compiled, with running metrics)", ExitCode.BAD_INPUT)
    for sig in (signal.SIGINT, signal.SIGTERM):  # the plant stops between steps: nodes closed, bag finished
        signal.signal(sig, request_stop)
    try:
        run = run_graph(files, overrides=overrides, bag=args.bag, storage=args.storage,
                        executor=args.executor, progress=progress)
    except ParameterError as exc:
        return error("gyro_run", exc, ExitCode.BAD_INPUT)
    except (GraphError, KeyboardInterrupt) as exc:
        if not STOP_REQUESTED.is_set():
            return error("gyro_run", exc, ExitCode.FAILURE)
        where = f"; the bag {args.bag} holds the steps recorded before it" if args.bag else ""
        print(f"gyro_run: interrupted{where}", file=sys.stderr)
        return ExitCode.INTERRUPTED
    cfg = run.cfg
    print(f"closed-loop run through the graph ({cfg.law.name}): {cfg.steps} steps of dt = {cfg.dt:g} in "
          f"{run.wall_time:.2f} s = {run.steps_per_second:.0f} steps/s ({args.executor} executor)")
    print(format_summary(summarize(run.trajectory, cfg)))
    if args.bag:
        print(f"bag: {args.bag}")
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())
