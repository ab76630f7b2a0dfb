"""The process exit codes every executable of gyro_loop uses."""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    """0 ok, 1 a failure while running, 2 bad input (a parameter, a file, a bag) before running, 130 a signal."""

    OK = 0
    FAILURE = 1
    BAD_INPUT = 2
    INTERRUPTED = 130
