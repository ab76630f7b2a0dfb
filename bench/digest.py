"""Print the core loop's trajectory digest: sha256 of state + estimates + control bytes.

A noisy 10-unit ABC run (10,000 steps, disturbance std 1.0, seed 0). A refactor that
claims to change no number must leave this digest as it was (see the issue notes).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"


def digest() -> str:
    """sha256 (hex) of the run's state, estimates and control arrays, in that order."""
    cfg = LoopConfig.from_files(CONFIG, overrides={"horizon": 10.0, "disturbance.noise_std": 1.0})
    traj = simulate(cfg)
    assert traj.estimates is not None
    h = hashlib.sha256()
    for array in (traj.state, traj.estimates, traj.control):
        h.update(array.tobytes())
    return h.hexdigest()


if __name__ == "__main__":
    print(digest())
