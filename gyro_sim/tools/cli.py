"""What every command-line tool shares: the installed config files and one way to fail."""

from __future__ import annotations

import sys
from pathlib import Path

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
