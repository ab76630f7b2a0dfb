"""What every command-line tool shares: the installed config files and one way to fail."""

from __future__ import annotations

import functools
import json
import math
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from gyro_sim.bag.paths import bag_around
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


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def json_text(value: Any, indent: int = 1) -> str:
    """``value`` as JSON that every parser reads: NaN and ±inf (not JSON) written as ``null``."""
    return json.dumps(_finite_or_none(value), indent=indent, allow_nan=False)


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


def output_file(path: Path, option: str, inputs: Sequence[Path] = (), force: bool = False,
                bag: Path | None = None) -> None:
    """Check, before any work, that the tool may write the file ``path``; else ``OutputError`` in one line.

    Refused: one of the ``inputs`` (a parameter file, a spec), a path in a bag directory or in ``bag``
    (the bag the run writes), a directory, and an existing regular file unless ``force``. A FIFO or a
    character device (``/dev/null``, ``/dev/stdout``) is a stream, not a file to keep: allowed.
    """
    target = path.resolve()
    for given in inputs:
        if given.exists() and target == given.resolve():
            raise OutputError(f"{option} {path} is an input of the run ({given}): it would be overwritten; "
                              "choose another path")
    if bag is not None:
        b = bag.resolve()
        if target == b or b in target.parents:
            raise OutputError(f"{option} {path} lies in the run's bag --bag {bag}; choose a path outside it")
    inside = bag_around(target)
    if inside is not None:
        raise OutputError(f"{option} {path} lies in the bag {inside}: a file there would corrupt it; choose a "
                          "path outside it")
    if path.is_dir():
        raise OutputError(f"{option} {path} is a directory, not a file")
    if path.is_file() and not force:
        raise OutputError(f"{option} {path} exists; --force replaces it")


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
