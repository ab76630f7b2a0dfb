"""Decoding recorded loop messages back into a ``Trajectory``."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from gyro_sim.config import LoopConfig
from gyro_sim.core_loop import Trajectory
from gyro_sim.topics import CONTROL, CONTROL_CODEC, ESTIMATES, ESTIMATES_CODEC, STATE, STATE_CODEC


def trajectory_from_raw(raw: Mapping[str, Sequence[bytes]], cfg: LoopConfig,
                        final_state: np.ndarray | None = None) -> Trajectory:
    """Build a trajectory from the CDR bytes of ``state``, ``control`` and ``estimates``.

    Raises:
        ValueError: if a topic does not hold exactly one message per step, in order.
    """
    expected = np.arange(cfg.steps, dtype=np.int64) * cfg.dt_ns
    decoded = {STATE: STATE_CODEC.decode_many(raw[STATE]), CONTROL: CONTROL_CODEC.decode_many(raw[CONTROL])}
    if raw.get(ESTIMATES):
        decoded[ESTIMATES] = ESTIMATES_CODEC.decode_many(raw[ESTIMATES])
    for topic, (stamps, _) in decoded.items():
        if not np.array_equal(stamps, expected):
            raise ValueError(f"'{topic}' does not hold one message per step in order "
                             f"({len(stamps)} messages for {cfg.steps} steps)")
    estimates = decoded[ESTIMATES][1] if ESTIMATES in decoded else None
    return Trajectory(np.arange(cfg.steps) * cfg.dt, decoded[STATE][1], decoded[CONTROL][1][:, :2].copy(),
                      estimates, np.full(4, np.nan) if final_state is None else final_state)
