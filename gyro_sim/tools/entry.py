"""The executables' entry points: a Ctrl-C or SIGTERM while a program is still importing ends it in one line.

Importing numpy, numba, rclpy and matplotlib takes 1–4 s, and a signal then gave Python's traceback
from inside some import. Each entry point installs a handler first, imports its program, puts the
previous handlers back and runs the program's ``main``, which handles signals in its own way (the
nodes in ``ros.runtime.main_for``, the tools with ``tools.cli.interruptible`` or their own).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from collections.abc import Callable
from types import FrameType

INTERRUPTED = 130
"""The exit code of a program ended by a signal while it started (as ``tools.cli.ExitCode.INTERRUPTED``)."""

PROGRAMS = {
    "plant_node": "gyro_sim.plant_node",
    "controller_node": "gyro_controller.controller_node",
    "estimator_node": "gyro_estimator.estimator_node",
    "recorder_node": "gyro_sim.bag.recorder_node",
    "player_node": "gyro_sim.bag.player_node",
    "gyro_node": "gyro_sim.gyro_node",
    "gyro_run": "gyro_sim.tools.run",
    "gyro_analyze": "gyro_sim.tools.analyze",
    "gyro_reproduce": "gyro_sim.tools.reproduce",
    "gyro_replay": "gyro_sim.tools.replay",
    "gyro_montecarlo": "gyro_sim.tools.montecarlo",
    "gyro_characterize": "gyro_sim.tools.characterize",
    "gyro_simulate": "gyro_sim.tools.simulate",
}
"""Executable → the module whose ``main()`` it runs (setup.py's console scripts point here)."""


def run(name: str) -> int:
    """Import the program ``name`` under a one-line signal handler, then run its ``main()``."""
    def starting(signum: int, frame: FrameType | None) -> None:
        print(f"{name}: interrupted while starting ({signal.Signals(signum).name})", file=sys.stderr)
        raise SystemExit(INTERRUPTED)

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) != signal.SIG_IGN:  # nohup and background jobs keep ignoring it
            previous[sig] = signal.signal(sig, starting)
    try:
        main: Callable[[], int | None] = importlib.import_module(PROGRAMS[name]).main
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    try:
        return int(main() or 0)
    except BrokenPipeError:  # `gyro_analyze BAG | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's flush goes nowhere
        return 0


def __getattr__(name: str) -> Callable[[], int]:
    """``entry.plant_node``, ``entry.gyro_run``, …: the entry point of each of ``PROGRAMS`` (PEP 562)."""
    if name not in PROGRAMS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

    def entry() -> int:
        return run(name)

    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = f"``{name}``: ``{PROGRAMS[name]}.main()``."
    return entry
