"""Decoding recorded loop messages back into a ``Trajectory``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gyro_sim.core.model import Matrix, Vector
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.ros.topics import CONTROL, CONTROL_CODEC, ESTIMATES, ESTIMATES_CODEC, STATE, STATE_CODEC


def trajectory_from_raw(raw: Mapping[str, Sequence[bytes]], cfg: LoopConfig,
                        final_state: Vector | None = None, complete: bool = True) -> Trajectory:
    """Build a trajectory from the CDR bytes of ``state``, ``control`` and ``estimates``.

    Args:
        raw: Messages per topic, in order.
        cfg: The run's configuration.
        final_state: x_N, if known.
        complete: If True, every topic must hold one message per step of the run;
            if False (a run that was stopped), the steps present on every topic.

    Raises:
        ValueError: if a topic does not hold one message per step, in order.
    """
    topics = [STATE, CONTROL] + ([ESTIMATES] if raw.get(ESTIMATES) else [])
    steps = cfg.steps if complete else min(len(raw[t]) for t in topics)
    codecs = {STATE: STATE_CODEC, CONTROL: CONTROL_CODEC, ESTIMATES: ESTIMATES_CODEC}
    expected = np.arange(steps, dtype=np.int64) * cfg.dt_ns
    decoded: dict[str, Matrix] = {}
    for topic in topics:
        stamps, values = codecs[topic].decode_many(raw[topic][:steps])
        if not np.array_equal(stamps, expected):
            raise ValueError(f"'{topic}' does not hold one message per step in order "
                             f"({len(raw[topic])} messages for {steps} steps)")
        decoded[topic] = values
    return Trajectory(np.arange(steps, dtype=np.float64) * cfg.dt, decoded[STATE], decoded[CONTROL][:, :2].copy(),
                      decoded.get(ESTIMATES), np.full(4, np.nan) if final_state is None else final_state)
