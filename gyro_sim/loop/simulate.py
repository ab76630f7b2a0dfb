"""The closed loop in plain numpy: the reference the ROS graph must equal bit for bit.

Each step k runs the same functions, in the same order, as the nodes do:
controller and estimator read x_k; the estimator publishes θ_k and moves to
θ_{k+1}; the controller computes u_k from x_k and θ_k; the plant integrates
x_k → x_{k+1} with u_k + d_k held over the period.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gyro_sim.core.disturbance import DisturbanceTable
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.model import ESTIMATE_NAMES, NO_STDDEV, Vector, to_vector
from gyro_sim.core.plant import Propagator
from gyro_sim.core.reference import ReferenceTable
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.controller import Controller


def simulate(cfg: LoopConfig, progress: Callable[[int], None] | None = None) -> Trajectory:
    """Run the closed loop of ``cfg`` in numpy.

    Args:
        cfg: Run configuration.
        progress: Called with the step index every 10,000 steps, if given.

    Returns:
        The sampled trajectory.
    """
    n = cfg.steps
    prop = Propagator(cfg.plant, cfg.dt, cfg.substeps, cfg.rate_table())
    disturbance = DisturbanceTable(cfg.disturbance, cfg.dt)
    state = np.empty((n, 4))
    control = np.empty((n, 2))
    adaptive = cfg.law.adaptive
    estimates = np.empty((n, len(ESTIMATE_NAMES))) if adaptive else None
    stddev = np.full((n, len(ESTIMATE_NAMES)), NO_STDDEV) if adaptive else None
    estimator = cfg.make_estimator() if adaptive else None
    sd = estimator.stddev() if estimator is not None else None
    x = cfg.initial_state.copy()
    model = cfg.initial_estimate if adaptive else cfg.nominal
    c1 = cfg.control_gains.c1
    reference = ReferenceTable(cfg.reference, cfg.dt)
    controller = Controller(cfg.law, cfg.dt)
    u_prev: Vector | None = None
    for k in range(n):
        q, dq = x[:2], x[2:]
        err = tracking_errors(q, dq, reference.at_step(k), c1)
        u = controller.control(q, dq, err, model, cfg.control_gains, cfg.correction_gains)
        state[k], control[k] = x, u
        if estimator is not None and estimates is not None and stddev is not None:
            estimates[k] = to_vector(model)
            if sd is not None:
                stddev[k] = sd
            estimator.update(q, dq, err.e2, u_prev)
            model, sd = estimator.estimate(), estimator.stddev()
        u_prev = u
        x = prop.step(x, u + disturbance.at_step(k), k)
        if progress is not None and k % 10000 == 0:
            progress(k)
    return Trajectory(np.arange(n, dtype=np.float64) * cfg.dt, state, control, estimates, x, stddev)
