"""The controller of a run: its law, gains and what the hold compensation needs.

The pure loop and the controller node both call ``Controller.control`` once a step, so
they compute u_k with the same operations in the same order.
"""

from __future__ import annotations

from gyro_controller.laws import ControlGains, ControlLaw, error_flow, sampled_backstepping
from gyro_sim.core.error_signals import TrackingErrors
from gyro_sim.core.model import Matrix, PlantParameters, Vector
from gyro_sim.core.plant import rk4_matrices
from gyro_sim.core.reference import Reference, ReferenceTable


class Controller:
    """u_k from x_k, its error signals and the model; with ``hold_compensation``, for the held u.

    Args:
        law: The control law.
        reference: q_d(t).
        dt: Control period h.
    """

    def __init__(self, law: ControlLaw, reference: Reference, dt: float) -> None:
        self._law = law
        self._dt = dt
        self._next = ReferenceTable(reference, dt, offset=1.0)
        self._flow: tuple[ControlGains, Matrix] | None = None
        self._sampled: tuple[PlantParameters, tuple[Matrix, Matrix]] | None = None

    def control(self, k: int, q: Vector, dq: Vector, err: TrackingErrors, model: PlantParameters,
                gains: ControlGains) -> Vector:
        """u_k; ``err`` are the error signals of x_k at t_k (shared with the estimator)."""
        if not gains.hold_compensation:
            return self._law.compute(q, dq, err, model, gains)
        if self._flow is None or self._flow[0] is not gains:
            self._flow = (gains, error_flow(gains, self._dt))
        if self._sampled is None or self._sampled[0] is not model:
            self._sampled = (model, rk4_matrices(model, self._dt))
        return sampled_backstepping(q, dq, err, model, gains, self._next.at_step(k), self._sampled[1],
                                    self._flow[1])
