"""Decoding recorded loop messages back into a ``Trajectory``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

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
            if False (a run that was stopped), the steps present on every topic.

    Estimates recorded in the older 7-value layout (no d̂, no 1σ) are read with d̂ = 0
    and 1σ = ``NO_STDDEV``. The run id is the ``header.frame_id`` of the first state; every
    message must carry it.

    Raises:
        ValueError: if a topic does not hold one message per step, in order.
        CdrError: if a topic's messages do not have the loop's layout.
    """
    topics = [STATE, CONTROL] + ([ESTIMATES] if raw.get(ESTIMATES) else [])
    steps = cfg.steps if complete else min(len(raw[t]) for t in topics)
    run = run_codecs((frame_id(raw[STATE][0]) or "") if raw[STATE] else "")
    codecs = {STATE: run.state, CONTROL: run.control, ESTIMATES: run.estimates}
    expected = np.arange(steps, dtype=np.int64) * cfg.dt_ns
    decoded: dict[str, Matrix] = {}
    for topic in topics:
        try:
            stamps, values = codecs[topic].decode_many(raw[topic][:steps])
        except CdrError:
            if topic != ESTIMATES:
                raise
            stamps, old = run.legacy_estimates.decode_many(raw[topic][:steps])
            values = np.hstack([old, np.zeros((len(old), 2)), np.full((len(old), len(ESTIMATE_NAMES)), NO_STDDEV)])
        if not np.array_equal(stamps, expected):
            raise ValueError(f"'{topic}' does not hold one message per step in order "
                             f"({len(raw[topic])} messages for {steps} steps)")
        decoded[topic] = values
    n = len(ESTIMATE_NAMES)
    est = decoded.get(ESTIMATES)
    return Trajectory(np.arange(steps, dtype=np.float64) * cfg.dt, decoded[STATE], decoded[CONTROL][:, :2].copy(),
                      None if est is None else est[:, :n].copy(),
                      np.full(4, np.nan) if final_state is None else final_state,
                      None if est is None else est[:, n:].copy())
