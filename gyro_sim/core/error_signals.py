"""The error signals of the backstepping design, eq. (8)-(10), shared by controller and estimator."""

from __future__ import annotations

from typing import NamedTuple

from gyro_sim.core.model import Matrix, Vector, matvec
from gyro_sim.core.reference import ReferenceSample


class TrackingErrors(NamedTuple):
    """Backstepping error signals of eq. (8)-(10).

    Attributes:
        e1: Tracking error q − q_d.
        alpha1: Virtual control α1 = −c1 e1 + q̇_d.
        e2: Velocity error q̇ − α1 (equal to Park's s = ė + λ e with λ = c1).
        alpha1_dot: α̇1 = −c1 (q̇ − q̇_d) + q̈_d.
    """

    e1: Vector
    alpha1: Vector
    e2: Vector
    alpha1_dot: Vector


def tracking_errors(q: Vector, dq: Vector, ref: ReferenceSample, c1: Matrix) -> TrackingErrors:
    """Return e1, α1, e2 and α̇1 for state (q, q̇) and reference sample ``ref`` (batch axes allowed)."""
    e1 = q - ref.position
    alpha1 = ref.velocity - matvec(c1, e1)
    e2 = dq - alpha1
    alpha1_dot = ref.acceleration - matvec(c1, dq - ref.velocity)
    return TrackingErrors(e1, alpha1, e2, alpha1_dot)
