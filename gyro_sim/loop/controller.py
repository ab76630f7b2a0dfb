"""The controller of a run: its law, applied to the estimates plus an optional adapted correction.

With ``correction.gamma`` > 0 the controller adapts a correction δ by the paper's law,
eq. (16), driven by its own e2, and computes u with θ̂ + δ. The estimator's θ̂ is then
free to be the best estimate of the plant (least squares), while δ gives the loop the
adaptive feedback the paper's design has: under noise the gradient law's wandering
estimates act as extra loop gain (a frozen model tracks 2× worse), and under the hold
its D̂ settles where the held u is right on average. The pure loop and the controller
node both call ``Controller.control`` once a step, with the same operations in order.
"""

from __future__ import annotations

import numpy as np

from gyro_controller.laws import ControlGains, ControlLaw
from gyro_estimator.adaptive import AdaptationGains, update_estimates
from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import PlantParameters, Vector


class Controller:
    """u_k from x_k, its error signals and the received model (estimates or nominal).

    Args:
        law: The control law.
        dt: Control period h.
    """

    def __init__(self, law: ControlLaw, dt: float) -> None:
        self._law = law
        self._dt = dt
        self.correction = PlantParameters(np.zeros((2, 2)), np.zeros((2, 2)), 0.0)
        """δ: what the controller adds to the received D̂, K̂, Ω̂_z (zero while off)."""

    def control(self, q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters, gains: ControlGains,
                correction: AdaptationGains | None) -> Vector:
        """u_k; ``err`` are the error signals of x_k, ``correction`` the γ of δ (None: off)."""
        if correction is None:
            return self._law.compute(q, dq, err, model, gains)
        d = self.correction
        used = PlantParameters(model.damping + d.damping, model.stiffness + d.stiffness, model.omega_z + d.omega_z,
                               model.disturbance)
        u = self._law.compute(q, dq, err, used, gains)
        self.correction = update_estimates(d, q, dq, err.e2, correction, self._dt)
        return u
