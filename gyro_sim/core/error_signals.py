"""The error signals of the backstepping design, eq. (8)-(10), shared by controller and estimator."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import State, inline_kernel, kernel, matvec2
from gyro_sim.core.model import Matrix, Vector
from gyro_sim.core.reference import ReferenceSample, reference_at

ERRORS = 8
"""Length of the error-signal vector: (e1, α1, e2, α̇1), two entries each."""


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


Errors = tuple[float, float, float, float, float, float, float, float]
"""(e1, α1, e2, α̇1) as a tuple (two entries each)."""


@inline_kernel
def errors_of(x: State, ref: tuple[float, float, float, float, float, float], c1: NDArray[np.float64]) -> Errors:
    """(e1, α1, e2, α̇1) for the state x = (q, q̇) and the reference (q_d, q̇_d, q̈_d)."""
    e1x, e1y = x[0] - ref[0], x[1] - ref[1]
    cx, cy = matvec2(c1, e1x, e1y)
    a1x, a1y = ref[2] - cx, ref[3] - cy
    vx, vy = matvec2(c1, x[2] - ref[2], x[3] - ref[3])
    return e1x, e1y, a1x, a1y, x[2] - a1x, x[3] - a1y, ref[4] - vx, ref[5] - vy


@inline_kernel
def error_signals(x: NDArray[np.float64], ref: tuple[float, float, float, float, float, float],
                  c1: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Write ``errors_of`` the array x = [q, q̇] into out."""
    e = errors_of((x[0], x[1], x[2], x[3]), ref, c1)
    out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7] = e


@kernel
def error_signals_at(k: int, dt: float, x: NDArray[np.float64], amplitude: NDArray[np.float64],
                     frequency: NDArray[np.float64], phase: NDArray[np.float64], c1: NDArray[np.float64],
                     out: NDArray[np.float64]) -> None:
    """``error_signals`` of x_k against the reference at t_k = k·dt."""
    error_signals(x, reference_at(amplitude, frequency, phase, k * dt), c1, out)


def tracking_errors(q: Vector, dq: Vector, ref: ReferenceSample, c1: Matrix) -> TrackingErrors:
    """Return e1, α1, e2 and α̇1 for state (q, q̇) and reference sample ``ref`` (one gyro)."""
    out = np.empty(ERRORS)
    sample = (float(ref.position[0]), float(ref.position[1]), float(ref.velocity[0]), float(ref.velocity[1]),
              float(ref.acceleration[0]), float(ref.acceleration[1]))
    error_signals(np.concatenate([q, dq]).astype(np.float64), sample, np.ascontiguousarray(c1, dtype=np.float64), out)
    return TrackingErrors(out[0:2], out[2:4], out[4:6], out[6:8])
