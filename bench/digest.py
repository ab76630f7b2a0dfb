"""Print the core loop's trajectory digest: sha256 of state + estimates + control bytes.

A noisy 10-unit ABC run with the gradient estimator (10,000 steps, disturbance std 1.0,
seed 0). A change that claims to leave the paper's loop alone must leave this digest as
it was (3fc31b4f…, see the issue notes). The estimates are the seven of the paper
(D̂, K̂, Ω̂_z): the d̂ columns added later are zero for the gradient law.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"


def digest() -> str:
    """sha256 (hex) of the run's state, estimates and control arrays, in that order."""
    cfg = LoopConfig.from_files(CONFIG, overrides={"horizon": 10.0, "disturbance.noise_std": 1.0})
    traj = simulate(cfg)
    assert traj.estimates is not None
    h = hashlib.sha256()
    assert not traj.estimates[:, 7:].any()
    for array in (traj.state, np.ascontiguousarray(traj.estimates[:, :7]), traj.control):
        h.update(array.tobytes())
    return h.hexdigest()


if __name__ == "__main__":
    print(digest())
