"""The closed loop without ROS: the reference the ROS graph must equal bit for bit.

Each step k runs the same kernels, in the same order, as the nodes do:
controller and estimator read x_k; the estimator publishes θ_k and moves to
θ_{k+1}; the controller computes u_k from x_k and θ_k; the plant integrates
x_k → x_{k+1} with u_k + d_k held over the period (``gyro_sim.loop.compiled``).
"""

from __future__ import annotations

from collections.abc import Callable

from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members


def simulate(cfg: LoopConfig, progress: Callable[[int], None] | None = None) -> Trajectory:
    """Run the closed loop of ``cfg`` on the compiled core, keeping every step.

    Args:
        cfg: Run configuration.
        progress: Called with the number of steps done after each chunk, if given.

    Returns:
        The sampled trajectory (estimates and their 1σ None for a law without adaptation).
    """
    members = Members([cfg])
    members.run(record=True, on_chunk=None if progress is None else (lambda k, _: progress(k)))
    return members.trajectories()[0]
