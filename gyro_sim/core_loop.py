"""The closed loop in plain numpy: the reference the ROS graph must equal bit for bit.

Each step k runs the same functions, in the same order, as the nodes do:
controller and estimator read x_k; the estimator publishes θ_k and moves to
θ_{k+1}; the controller computes u_k from x_k and θ_k; the plant integrates
x_k → x_{k+1} with u_k + d_k held over the period.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from gyro_controller.laws import tracking_errors
from gyro_estimator.adaptive import update_estimates
from gyro_sim.config import LoopConfig
from gyro_sim.disturbance import disturbance_sequence
from gyro_sim.model import to_vector
from gyro_sim.plant import Propagator
from gyro_sim.reference import ReferenceTable

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Trajectory:
    """One run, sampled at the control instants t_k = k·dt, k = 0 … N−1.

    Attributes:
        time: t_k (non-dimensional), shape (N,).
        state: [x, y, ẋ, ẏ] at t_k, shape (N, 4).
        control: u_k = [u_x, u_y], shape (N, 2).
        estimates: θ_k = (D̂_xx, D̂_xy, D̂_yy, K̂_xx, K̂_xy, K̂_yy, Ω̂_z), shape (N, 7),
            or None for a law without adaptation.
        final_state: x_N after the last period, shape (4,).
    """

    time: Array
    state: Array
    control: Array
    estimates: Array | None
    final_state: Array


def simulate(cfg: LoopConfig, progress: Callable[[int], None] | None = None) -> Trajectory:
    """Run the closed loop of ``cfg`` in numpy.

    Args:
        cfg: Run configuration.
        progress: Called with the step index every 10,000 steps, if given.

    Returns:
        The sampled trajectory.
    """
    n = cfg.steps
    prop = Propagator(cfg.plant, cfg.dt, cfg.substeps)
    disturbance = disturbance_sequence(cfg.disturbance, n, cfg.dt)
    state = np.empty((n, 4))
    control = np.empty((n, 2))
    estimates = np.empty((n, 7)) if cfg.law.adaptive else None
    x = cfg.initial_state.copy()
    model = cfg.initial_estimate if cfg.law.adaptive else cfg.nominal
    c1 = cfg.control_gains.c1
    reference = ReferenceTable(cfg.reference, cfg.dt)
    for k in range(n):
        q, dq = x[:2], x[2:]
        err = tracking_errors(q, dq, reference.at_step(k), c1)
        u = cfg.law.compute(q, dq, err, model, cfg.control_gains)
        state[k], control[k] = x, u
        if estimates is not None:
            estimates[k] = to_vector(model)
            model = update_estimates(model, q, dq, err.e2, cfg.adaptation_gains, cfg.dt)
        x = prop.step(x, u + disturbance[k])
        if progress is not None and k % 10000 == 0:
            progress(k)
    return Trajectory(np.arange(n) * cfg.dt, state, control, estimates, x)
