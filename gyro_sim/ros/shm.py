"""Fast DDS shared-memory segments whose participant is dead: found by their lock, reclaimed at a node's start.

A participant's segment ``/dev/shm/fastrtps_<id>`` comes with ``fastrtps_<id>_el``, on which the live
participant holds an exclusive ``flock`` for its whole life (Fast DDS's RobustExclusiveLock). A SIGKILLed
process cannot release it, so the lock is free and the segment (512 KiB by default) stays until someone
removes it; Fast DDS 2.14 does not. Removing a file that another process still maps is safe: the mapping
lives until it is unmapped. Port files (``fastrtps_port*``) are shared by every participant of a domain
and left alone.
"""

from __future__ import annotations

import fcntl
import time
from collections.abc import Container
from pathlib import Path

SHM = Path("/dev/shm")
MIN_AGE = 10.0
"""Seconds a lock file must exist before it is judged: a starting participant takes its lock within ms."""


def stale_segments(shm: Path = SHM, since: float = 0.0, keep: Container[str] = (), min_age: float = MIN_AGE,
                   ) -> list[Path]:
    """The files of segments whose owner is gone: segment and lock file, made after ``since`` (epoch s).

    Args:
        shm: Where Fast DDS puts its segments.
        since: Only lock files modified after this time.
        keep: Names to leave alone (e.g. what was there before a test run).
        min_age: Only lock files older than this [s].
    """
    stale: list[Path] = []
    if not shm.is_dir():
        return stale
    now = time.time()
    for el in shm.glob("fastrtps_*_el"):
        if el.name.startswith("fastrtps_port"):
            continue
        segment = el.with_name(el.name.removesuffix("_el"))
        if el.name in keep or segment.name in keep:
            continue
        try:
            mtime = el.stat().st_mtime
            if mtime < since or now - mtime < min_age:
                continue
            with el.open("rb") as f:
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    continue  # a live participant holds it
                fcntl.flock(f, fcntl.LOCK_UN)
        except OSError:  # gone meanwhile, or not ours to read
            continue
        stale += [p for p in (segment, el) if p.exists()]
    return stale


def reclaim_stale_segments(shm: Path = SHM) -> int:
    """Remove the segments of dead participants; return how many bytes were freed (0 if none, or not allowed)."""
    freed = 0
    for path in stale_segments(shm):
        try:
            size = path.stat().st_size
            path.unlink()
        except OSError:
            continue
        freed += size
    return freed
