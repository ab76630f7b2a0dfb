"""Decoding recorded loop messages back into a ``Trajectory`` (and, behind a pick-off, what the loop saw)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import ESTIMATE_NAMES, NO_STDDEV, Matrix, Vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.ros.cdr import CdrError, frame_id
from gyro_sim.ros.topics import CONTROL, ESTIMATES, MEASURED, OBSERVED, STATE, run_codecs


def trajectory_from_raw(raw: Mapping[str, Sequence[bytes]], cfg: LoopConfig,
                        final_state: Vector | None = None, complete: bool = True) -> Trajectory:
    """Build a trajectory from the CDR bytes of ``state``, ``control`` and ``estimates``.

    Args:
        raw: Messages per topic, in order.
        cfg: The run's configuration.
        final_state: x_N, if known.
        complete: If True, every topic must hold one message per step of the run;
            if False (a run that was stopped, a recorder that joined late or lost messages), the
            longest run of consecutive steps present on every topic (the latest of equal ones).

    Estimates recorded in the older 7-value layout (no d̂, no 1σ) are read with d̂ = 0
    and 1σ = ``NO_STDDEV``. The run id is the ``header.frame_id`` of the first state; every
    message must carry it.

    Raises:
        ValueError: if a topic does not hold one message per step, in order (``complete``), or its
            messages are out of order or no step is on every topic (not ``complete``).
        CdrError: if a topic's messages do not have the loop's layout.
    """
    topics = [STATE, CONTROL] + ([ESTIMATES] if raw.get(ESTIMATES) else [])
    run = run_codecs((frame_id(raw[STATE][0]) or "") if raw[STATE] else "")
    codecs = {STATE: run.state, CONTROL: run.control, ESTIMATES: run.estimates}
    decoded: dict[str, tuple[NDArray[np.int64], Matrix]] = {}
    for topic in topics:
        messages = raw[topic][: cfg.steps] if complete else raw[topic]
        try:
            stamps, values = codecs[topic].decode_many(messages)
        except CdrError:
            if topic != ESTIMATES:
                raise
            stamps, old = run.legacy_estimates.decode_many(messages)
            values = np.hstack([old, np.zeros((len(old), 2)), np.full((len(old), len(ESTIMATE_NAMES)), NO_STDDEV)])
        decoded[topic] = stamps, values
    if complete:
        for topic, (stamps, _) in decoded.items():
            if len(stamps) < cfg.steps or not np.array_equal(stamps[: cfg.steps],
                                                             np.arange(cfg.steps, dtype=np.int64) * cfg.dt_ns):
                raise ValueError(f"'{topic}' does not hold one message per step in order "
                                 f"({len(raw[topic])} messages for {cfg.steps} steps)")
        first, steps = 0, cfg.steps
        rows = {topic: values[:steps] for topic, (_, values) in decoded.items()}
    else:
        first, steps, rows = _longest_common_run(decoded, cfg.dt_ns)
    n = len(ESTIMATE_NAMES)
    est = rows[ESTIMATES][:steps] if ESTIMATES in rows else None
    return Trajectory((first + np.arange(steps, dtype=np.float64)) * cfg.dt, rows[STATE][:steps],
                      rows[CONTROL][:steps, :2].copy(), None if est is None else est[:, :n].copy(),
                      np.full(4, np.nan) if final_state is None else final_state,
                      None if est is None else est[:, n:].copy())


def _longest_common_run(decoded: Mapping[str, tuple[NDArray[np.int64], Matrix]],
                        dt_ns: int) -> tuple[int, int, dict[str, Matrix]]:
    """The longest run of consecutive steps on every topic (the latest of equal ones): first step, length, rows."""
    common: NDArray[np.int64] | None = None
    for topic, (stamps, _) in decoded.items():
        if np.any(np.diff(stamps) <= 0):
            raise ValueError(f"'{topic}' holds messages out of order")
        on_step = stamps[stamps % dt_ns == 0] // dt_ns
        common = on_step if common is None else np.intersect1d(common, on_step, assume_unique=True)
    if common is None or len(common) == 0:
        raise ValueError("no step has its message on every topic (" + ", ".join(
            f"'{t}': {len(s)}" for t, (s, _) in decoded.items()) + " messages)")
    breaks = np.flatnonzero(np.diff(common) != 1) + 1
    starts, ends = np.append(0, breaks), np.append(breaks, len(common))
    best = int(np.flatnonzero((ends - starts) == (ends - starts).max())[-1])
    first, steps = int(common[starts[best]]), int(ends[best] - starts[best])
    rows = {topic: values[np.searchsorted(stamps, first * dt_ns) + np.arange(steps)]
            for topic, (stamps, values) in decoded.items()}
    return first, steps, rows


@dataclass(frozen=True)
class SeenByTheLoop:
    """Behind a pick-off, what the loop saw at the trajectory's steps (the trajectory's state is the truth).

    Attributes:
        measured: y_k, the pick-off's samples (``measured_position``), (n, 2) [q0].
        observed: [q̂, q̇̂], the Kalman filter's after y_k (``observed_state``), which the law read, (n, 4).
    """

    measured: Matrix
    observed: Matrix


def seen_from_raw(raw: Mapping[str, Sequence[bytes]], trajectory: Trajectory, cfg: LoopConfig) -> SeenByTheLoop | None:
    """The ``measured_position`` and ``observed_state`` of the trajectory's steps, or None if the bag has not both.

    Raises:
        ValueError: if they do not hold a message of every step of the trajectory.
        CdrError: if their messages do not have the loop's layout.
    """
    if not raw.get(MEASURED) or not raw.get(OBSERVED) or not raw.get(STATE):
        return None
    run = run_codecs(frame_id(raw[STATE][0]) or "")
    steps = np.rint(trajectory.time / cfg.dt).astype(np.int64) * cfg.dt_ns
    rows = []
    for topic, codec in ((MEASURED, run.measured), (OBSERVED, run.state)):
        stamps, values = codec.decode_many(raw[topic])
        at = np.searchsorted(stamps, steps)
        if np.any(at >= len(stamps)) or not np.array_equal(stamps[np.minimum(at, len(stamps) - 1)], steps):
            raise ValueError(f"'{topic}' does not hold a message of every step of the trajectory")
        rows.append(values[at])
    return SeenByTheLoop(rows[0], rows[1])
