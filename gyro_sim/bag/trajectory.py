"""Decoding recorded loop messages back into a ``Trajectory``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import ESTIMATE_NAMES, NO_STDDEV, Matrix, Vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.ros.cdr import CdrError, frame_id
from gyro_sim.ros.topics import CONTROL, ESTIMATES, STATE, run_codecs


def trajectory_from_raw(raw: Mapping[str, Sequence[bytes]], cfg: LoopConfig,
                        final_state: Vector | None = None, complete: bool = True) -> Trajectory:
    """Build a trajectory from the CDR bytes of ``state``, ``control`` and ``estimates``.

    Args:
        raw: Messages per topic, in order.
        cfg: The run's configuration.
        final_state: x_N, if known.
        complete: If True, every topic must hold one message per step of the run;
            if False (a run that was stopped, a recorder that joined late), the steps present on
            every topic from the latest first one on, up to the first missing one.

    Estimates recorded in the older 7-value layout (no d̂, no 1σ) are read with d̂ = 0
    and 1σ = ``NO_STDDEV``. The run id is the ``header.frame_id`` of the first state; every
    message must carry it.

    Raises:
        ValueError: if a topic does not hold one message per step, in order.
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
    first = 0 if complete else max((int(s[0]) // cfg.dt_ns if len(s) else 0) for s, _ in decoded.values())
    rows: dict[str, Matrix] = {}
    steps = cfg.steps
    for topic, (stamps, values) in decoded.items():
        start = int(np.searchsorted(stamps, first * cfg.dt_ns))
        expected = (first + np.arange(len(stamps) - start, dtype=np.int64)) * cfg.dt_ns
        run_length = len(expected) if complete else int(np.argmin(np.append(stamps[start:] == expected, False)))
        if complete and (len(stamps) < cfg.steps or not np.array_equal(stamps, expected[: cfg.steps])):
            raise ValueError(f"'{topic}' does not hold one message per step in order "
                             f"({len(raw[topic])} messages for {cfg.steps} steps)")
        steps = min(steps, run_length)
        rows[topic] = values[start:]
    n = len(ESTIMATE_NAMES)
    est = rows[ESTIMATES][:steps] if ESTIMATES in rows else None
    return Trajectory((first + np.arange(steps, dtype=np.float64)) * cfg.dt, rows[STATE][:steps],
                      rows[CONTROL][:steps, :2].copy(), None if est is None else est[:, :n].copy(),
                      np.full(4, np.nan) if final_state is None else final_state,
                      None if est is None else est[:, n:].copy())
