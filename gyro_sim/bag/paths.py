"""Where a bag is, and where a new bag or an output may go: checked before the first step, in one line."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from gyro_sim.core.parameters import ParameterError


def check_bag_path(path: Path, name: str = "parameter 'recorder.path'") -> None:
    """A bag directory must not exist yet and must be creatable (nearest existing ancestor: a writable directory).

    Args:
        path: The bag directory.
        name: What gave it, for the message (a parameter, an option).

    Raises:
        ParameterError: saying which and how to fix it, before the first step.
    """
    if path.exists():
        raise ParameterError(f"{name} = '{path}' exists; allowed: a path that does not exist "
                             "yet (rosbag2 does not overwrite a bag either)")
    inside = bag_around(path)
    if inside is not None:
        raise ParameterError(f"{name} = '{path}' lies inside the bag {inside}; allowed: a path outside any bag")
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:  # missing directories are created, as rosbag2 does
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ParameterError(f"{name} = '{path}': '{ancestor}' is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ParameterError(f"{name} = '{path}': the directory '{ancestor}' is not writable")


def bag_around(path: Path) -> Path | None:
    """The bag directory ``path`` lies in (one holding metadata.yaml or an .mcap/.db3 file), if any."""
    return next((p for p in path.parents if (p / "metadata.yaml").exists() or has_storage(p)), None)


def has_storage(path: str | Path) -> bool:
    """A directory that holds an mcap or sqlite3 file."""
    path = Path(path)
    return path.is_dir() and any(p.suffix in (".mcap", ".db3") for p in path.iterdir())


def within(a: Path, b: Path) -> bool:
    """Is ``a`` the path ``b``, or does it lie inside it (symbolic links resolved)?"""
    a, b = a.resolve(), b.resolve()
    return a == b or b in a.parents


def nested(a: Path, b: Path) -> bool:
    """Is ``a`` the path ``b``, or does one lie inside the other (symbolic links resolved)?"""
    return within(a, b) or within(b, a)


def remove_earlier_bag(path: Path, keep: Path | None = None) -> None:
    """Remove the bag an earlier run left at ``path``; anything else there is the user's and stays.

    Args:
        path: Where the new bag goes.
        keep: A bag that must survive (the source of a re-estimation), if any.

    Raises:
        ParameterError: if ``path`` is a symbolic link, holds other files, or is (or holds, or lies in) ``keep``.
    """
    if not path.exists() and not path.is_symlink():
        return
    if path.is_symlink():
        raise ParameterError(f"{path} is a symbolic link: it is not followed or removed; move it away or choose "
                             "another --out")
    if keep is not None and nested(path, keep):
        raise ParameterError(f"{path} is where the source bag {keep} lies: it would be destroyed; choose "
                             "another --out")
    own = path.is_dir() and (path / "metadata.yaml").is_file() and all(
        p.name == "metadata.yaml" or p.suffix in (".mcap", ".db3") for p in path.iterdir())
    if not own:
        raise ParameterError(f"{path} exists and is not a bag of an earlier run: move it away or choose another --out")
    shutil.rmtree(path)
