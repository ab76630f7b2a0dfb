"""gyro_montecarlo: a Monte Carlo study of the closed loop on the batch core, in chunks (threads or Dask tasks).

    gyro_montecarlo SPEC.yaml --out DIR [--workers N [--processes] | --scheduler tcp://HOST:8786]

writes DIR/members.csv (one row per member: parameters and metrics), DIR/report.md (success rate
and percentiles per grid point, the worst members with the command that re-runs each through the
ROS graph), DIR/ecdf.png and DIR/omega_error_vs_parameters.png.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import ParameterError
from gyro_sim.montecarlo.report import point_summary, summary_markdown, write_report
from gyro_sim.montecarlo.run import (
    DEFAULT_CHUNK,
    Engine,
    StudyInterrupted,
    auto_workers,
    default_workers,
    run_study,
)
from gyro_sim.montecarlo.spec import load_spec
from gyro_sim.tools.cli import OutputError, error, output_dir

SCHEDULER = re.compile(r"[a-z]+://[^\s/:]+(:[0-9]{1,5})?")
"""A Dask scheduler address: protocol, host and optional port."""
OUTPUTS = ("members.csv", "report.md", "ecdf.png", "omega_error_vs_parameters.png", "members")
"""What a study writes into --out (``members/``: the worst members' parameter files)."""


def study_dir(out: Path) -> bool:
    """Check that ``out`` is new, empty or an earlier study's; True if an earlier study is there (to be replaced).

    Raises:
        OutputError: if it holds other files, or a symbolic link where the study writes (writing through
            it would change a file elsewhere).
    """
    if not out.is_dir():
        return False
    present = sorted(p.name for p in out.iterdir())
    members = out / "members"
    inner = sorted(p.name for p in members.iterdir()) if members.is_dir() and not members.is_symlink() else []
    foreign = [n for n in present if n not in OUTPUTS] + [f"members/{n}" for n in inner
                                                           if not (n.startswith("member_") and n.endswith(".yaml"))]
    if foreign:
        raise OutputError(f"--out {out} holds files that are not a study's ({', '.join(foreign[:3])}"
                          f"{', …' if len(foreign) > 3 else ''}): choose a new or empty directory")
    links = [n for n in present if (out / n).is_symlink()] + [f"members/{n}" for n in inner
                                                               if (members / n).is_symlink()]
    if links:
        raise OutputError(f"--out {out}: {links[0]} is a symbolic link; a study writes only files of its own")
    return bool(present)


class ProgressBar:
    """``members 250/1000 [#####...............] 25 %  12 s, ~36 s left`` on stderr."""

    def __init__(self, width: int = 30) -> None:
        self._start = time.perf_counter()
        self._width = width
        self._tty = sys.stderr.isatty()
        self._shown = -1

    def __call__(self, done: int, total: int) -> None:
        """Show that ``done`` of ``total`` members have finished."""
        pct = 100 * done // max(total, 1)
        if not self._tty and pct // 10 == self._shown // 10 and done < total:
            return  # in a log, one line per 10 %
        self._shown = pct
        elapsed = time.perf_counter() - self._start
        left = elapsed * (total - done) / done if done else float("nan")
        bar = "#" * (self._width * done // max(total, 1))
        line = f"members {done}/{total} [{bar:<{self._width}}] {pct:3d} %  {elapsed:.0f} s, ~{left:.0f} s left"
        end = "\n" if done >= total or not self._tty else ""
        print(("\r" if self._tty else "") + line, end=end, file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_montecarlo``."""
    parser = argparse.ArgumentParser(prog="gyro_montecarlo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", type=Path, help="Monte Carlo spec (YAML; see gyro_sim/montecarlo/spec.py)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--workers", type=int,
                        help="threads of this process that run the chunks (the compiled core releases the GIL); "
                             f"1 = one chunk after the other (default: one per core, {default_workers()} here)")
    parser.add_argument("--processes", action="store_true",
                        help="run the --workers as a Dask LocalCluster of processes instead (each loads numba: "
                             "~3-5 s more)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    parser.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, help="members per task")
    parser.add_argument("--members", type=int, help="override the spec's draws per grid point")
    args = parser.parse_args(argv)
    if (args.workers is not None and args.workers < 1) or args.chunk < 1:
        return error("gyro_montecarlo", "--workers and --chunk must be >= 1", ExitCode.BAD_INPUT)
    if args.workers is not None and args.workers > default_workers():  # 1,000 processes ran out of memory
        return error("gyro_montecarlo", f"--workers {args.workers}: at most {default_workers()} here (one per core "
                     "this process may use); for more, a cluster's --scheduler", ExitCode.BAD_INPUT)
    try:
        spec = load_spec(args.spec)
        if args.members is not None:
            from dataclasses import replace

            if args.members < 1:
                raise ParameterError(f"--members {args.members}: allowed: >= 1")
            spec = replace(spec, members=args.members)
        if args.scheduler is not None and not SCHEDULER.fullmatch(args.scheduler):
            raise ParameterError(f"--scheduler {args.scheduler!r} is not a scheduler address; allowed: "
                                 "PROTOCOL://HOST:PORT, e.g. tcp://10.0.0.5:8786")
        replacing = study_dir(args.out)
        output_dir(args.out)
    except (ParameterError, OutputError) as exc:
        return error("gyro_montecarlo", exc, ExitCode.BAD_INPUT)
    if replacing:
        print(f"gyro_montecarlo: replacing the earlier study in {args.out}", file=sys.stderr)
        for old in (args.out / "members").glob("member_*.yaml"):
            old.unlink()
    engine = Engine(auto_workers(spec, args.chunk) if args.workers is None else args.workers, args.scheduler,
                    args.processes)
    print(f"gyro_montecarlo: {spec.size} members ({spec.members} × {spec.point_count} grid points) on "
          f"{engine.label}, chunks of {args.chunk}", file=sys.stderr)
    start = time.perf_counter()
    try:
        rows = run_study(spec, engine, args.chunk, ProgressBar())
    except ParameterError as exc:
        return error("gyro_montecarlo", exc, ExitCode.BAD_INPUT)
    except StudyInterrupted as stop:
        if stop.rows:
            write_report(stop.rows, spec, args.out, engine.label, time.perf_counter() - start)
        where = f"; their table and report in {args.out}" if stop.rows else ""
        print(f"\ngyro_montecarlo: {stop}{where}", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)
    except (OSError, ValueError) as exc:  # e.g. no scheduler at that address, or one Dask cannot parse
        return error("gyro_montecarlo", f"{engine.label}: {exc}", ExitCode.FAILURE)
    wall = time.perf_counter() - start
    report = write_report(rows, spec, args.out, engine.label, wall)
    print(summary_markdown(point_summary(rows, spec), spec))
    print(f"{len(rows)} members in {wall:.1f} s; table {args.out / 'members.csv'}, report {report}")
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())
