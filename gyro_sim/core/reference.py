"""Reference trajectory q_d(t) of the drive and sense axes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import Vector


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
    _minus_w: Vector = field(init=False, repr=False, compare=False)
    _minus_w2: Vector = field(init=False, repr=False, compare=False)

    def at(self, t: float | NDArray[np.floating[Any]]) -> ReferenceSample:
        """Evaluate the reference and its first two derivatives at time t.

        With an array of n times, each field has shape (n, 2).
        """
        arg = np.multiply.outer(t, self.frequency) + self.phase
        c = self.amplitude * np.cos(arg)
        return ReferenceSample(c, self._minus_w * (self.amplitude * np.sin(arg)), self._minus_w2 * c)

    def __post_init__(self) -> None:
        """Compute −ω and −ω² once: ``at`` runs twice a step in the loop."""
        object.__setattr__(self, "_minus_w", -self.frequency)
        object.__setattr__(self, "_minus_w2", -self.frequency * self.frequency)


class ReferenceTable:
    """The reference on the control grid t_k = k·dt, evaluated in vectorised blocks.

    The loop needs q_d at every step in two nodes; a block of ``BLOCK`` steps at
    once costs about what two single evaluations do. Every user (the pure loop
    and each node) computes the same blocks, so all see the same bits.
    """

    BLOCK = 4096

    def __init__(self, reference: Reference, dt: float) -> None:
        """Tabulate ``reference`` for control period ``dt``."""
        self._reference = reference
        self._dt = dt
        self._block = -1
        self._rows: tuple[Vector, Vector, Vector] = (np.empty(0), np.empty(0), np.empty(0))

    def at_step(self, k: int) -> ReferenceSample:
        """q_d, q̇_d, q̈_d at t_k = k·dt."""
        block, i = divmod(k, self.BLOCK)
        if block != self._block:
            self._fill(block)
        pos, vel, acc = self._rows
        return ReferenceSample(pos[i], vel[i], acc[i])

    def _fill(self, block: int) -> None:
        pos, vel, acc = self._reference.at(np.arange(block * self.BLOCK, (block + 1) * self.BLOCK) * self._dt)
        self._rows = (pos, vel, acc)
        self._block = block
