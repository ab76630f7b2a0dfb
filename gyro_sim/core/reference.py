"""Reference trajectory q_d(t) of the drive and sense axes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import kernel
from gyro_sim.core.model import Vector


@kernel
def reference_at(amplitude: Vector, frequency: Vector, phase: Vector,
                 t: float) -> tuple[float, float, float, float, float, float]:
    """(x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d) at time t (non-dimensional)."""
    arg0, arg1 = t * frequency[0] + phase[0], t * frequency[1] + phase[1]
    c0, c1 = amplitude[0] * np.cos(arg0), amplitude[1] * np.cos(arg1)
    w0, w1 = -frequency[0], -frequency[1]
    return (c0, c1, w0 * (amplitude[0] * np.sin(arg0)), w1 * (amplitude[1] * np.sin(arg1)),
            (w0 * frequency[0]) * c0, (w1 * frequency[1]) * c1)


@kernel
def reference_table(amplitude: Vector, frequency: Vector, phase: Vector,
                    times: NDArray[np.float64]) -> NDArray[np.float64]:
    """``reference_at`` at each of n times: shape (n, 6)."""
    out = np.empty((len(times), 6))
    for i in range(len(times)):  # entry by entry: a row's assignment compiles numba's shape-mismatch error (~2 s)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = reference_at(amplitude, frequency, phase,
                                                                                        times[i])
    return out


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

    def at(self, t: float | NDArray[np.floating[Any]]) -> ReferenceSample:
        """Evaluate the reference and its first two derivatives at time t.

        With an array of n times, each field has shape (n, 2).
        """
        times = np.asarray(t, dtype=np.float64)
        table = reference_table(self.amplitude, self.frequency, self.phase, times.reshape(-1))
        table = table.reshape(*times.shape, 6)
        return ReferenceSample(table[..., 0:2], table[..., 2:4], table[..., 4:6])

    def __post_init__(self) -> None:
        """Hold the parameters as contiguous float arrays, as the kernels take them."""
        for name in ("amplitude", "frequency", "phase"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.float64))

    @property
    def arrays(self) -> tuple[Vector, Vector, Vector]:
        """(amplitude, frequency, phase): the arguments of ``reference_at``."""
        return self.amplitude, self.frequency, self.phase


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
