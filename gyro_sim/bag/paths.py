"""Where a new bag may go: checked before the first step, in one line."""

from __future__ import annotations

import os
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
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:  # missing directories are created, as rosbag2 does
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ParameterError(f"{name} = '{path}': '{ancestor}' is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ParameterError(f"{name} = '{path}': the directory '{ancestor}' is not writable")
