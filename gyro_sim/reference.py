"""Reference trajectory q_d(t) of the drive and sense axes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]


class ReferenceSample(NamedTuple):
    """q_d, q̇_d and q̈_d at one time (non-dimensional)."""

    position: Vector
    velocity: Vector
    acceleration: Vector


@dataclass(frozen=True)
class Reference:
    """x_d = A1 cos(ω1 t + φ1), y_d = A2 cos(ω2 t + φ2).

    Attributes:
        amplitude: [A1, A2], non-dimensional length (units of q0).
        frequency: [ω1, ω2], non-dimensional (units of ω0).
        phase: [φ1, φ2] [rad].
    """

    amplitude: Vector
    frequency: Vector
    phase: Vector

    def at(self, t: float) -> ReferenceSample:
        """Evaluate the reference and its first two derivatives at time t."""
        arg = self.frequency * t + self.phase
        c = self.amplitude * np.cos(arg)
        return ReferenceSample(c, self._minus_w * (self.amplitude * np.sin(arg)), self._minus_w2 * c)

    def __post_init__(self) -> None:
        # −ω and −ω², computed once: at() runs twice a step in the loop.
        object.__setattr__(self, "_minus_w", -self.frequency)
        object.__setattr__(self, "_minus_w2", -self.frequency * self.frequency)
