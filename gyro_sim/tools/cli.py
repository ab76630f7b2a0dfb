"""What every command-line tool shares: the installed config files and one way to fail."""

from __future__ import annotations

import functools
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Protocol

from gyro_sim.core.exit_codes import ExitCode


def default_config(name: str = "abc.yaml") -> Path:
    """An installed ``config/`` file of the gyro_loop package.

    Found via ament_index; without AMENT_PREFIX_PATH, in this interpreter's prefix
    (where `make` installs the package).
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("gyro_loop"))
    except (OSError, LookupError, ImportError):
        share = Path(sys.prefix) / "share" / "gyro_loop"
    return share / "config" / name


def error(prog: str, exc: BaseException | str, code: ExitCode) -> int:
    """Print ``prog: error: …`` on stderr, one line; return ``code`` for ``main`` to return."""
    print(f"{prog}: error: {exc}", file=sys.stderr)
    return int(code)


class OutputError(ValueError):
    """An output directory that cannot be made or written."""


def output_dir(path: Path, option: str = "--out") -> Path:
    """Make ``path`` a writable directory (with its parents), or raise ``OutputError`` saying why in one line."""
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path} is a file, not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".gyro_loop_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from exc
    return path


class Main(Protocol):
    """A tool's entry point: ``main(argv)`` → exit code."""

    def __call__(self, argv: list[str] | None = None) -> int:
        """Run the tool on ``argv`` (default: ``sys.argv[1:]``)."""


def interruptible(prog: str) -> Callable[[Main], Main]:
    """``main`` ends at Ctrl-C or SIGTERM in one line with exit 130, not a traceback and −2 (or −15).

    What the tool wrote so far stays; the line says that it may be incomplete.
    """
    def wrap(main: Main) -> Main:
        @functools.wraps(main)
        def run(argv: list[str] | None = None) -> int:
            def terminate(signum: int, frame: FrameType | None) -> None:
                raise KeyboardInterrupt

            previous = signal.signal(signal.SIGTERM, terminate)
            try:
                return main(argv)
            except KeyboardInterrupt:
                print(f"{prog}: interrupted; what it wrote so far may be incomplete", file=sys.stderr)
                return int(ExitCode.INTERRUPTED)
            finally:
                signal.signal(signal.SIGTERM, previous)

        return run

    return wrap
