"""Seeded external disturbances d(t) on the control grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.lookahead import Lookahead


@dataclass(frozen=True)
class DisturbanceSpec:
    """Disturbance d = noise_std·randn held over ``sample_steps`` + a step.

    Attributes:
        noise_std: Standard deviation of the random part (1.0 is the paper's randn).
        sample_steps: Control periods over which one random sample is held (≥ 1).
        seed: Seed of the random generator (numpy PCG64).
        step_amplitude: [d_x, d_y] of the step, non-dimensional force.
        step_time: Time at which the step starts (non-dimensional; rounded up to the grid).
    """

    noise_std: float = 0.0
    sample_steps: int = 1
    seed: int = 0
    step_amplitude: tuple[float, float] = (0.0, 0.0)
    step_time: float = 0.0

    def step_index(self, dt: float) -> int:
        """Index of the first control period the step acts in (step_time rounded up to the grid)."""
        return max(int(np.ceil(self.step_time / dt - 1e-9)), 0)


class DisturbanceStream:
    """d_k in consecutive blocks of steps: memory O(block), the same bits as one whole sequence.

    numpy's Generator draws the same normals in pieces as in one call, so a run that asks
    for blocks sees exactly ``disturbance_sequence``'s values.

    Args:
        spec: The disturbance.
        dt: Control period (non-dimensional).
    """

    def __init__(self, spec: DisturbanceSpec, dt: float) -> None:
        self._spec = spec
        self._step_from = spec.step_index(dt)
        self._step = np.asarray(spec.step_amplitude, dtype=float)
        self._rng = np.random.default_rng(spec.seed) if spec.noise_std != 0.0 else None
        self._samples = np.empty((0, 2))
        self._first = 0  # sample index of self._samples[0]
        self._next = 0  # with one sample a period: the first step of the next block

    def block(self, start: int, stop: int) -> NDArray[np.float64]:
        """d_k for k = start … stop − 1 (shape (stop − start, 2)).

        Blocks must not go backwards; with one sample a period they must be consecutive.
        """
        d = np.empty((stop - start, 2))
        self.block_into(start, stop, d)
        return d

    def block_into(self, start: int, stop: int, out: NDArray[np.float64]) -> None:
        """Write ``block(start, stop)`` into ``out`` (shape (stop − start, 2), C-contiguous)."""
        if self._rng is not None and stop > start and self._spec.sample_steps == 1:
            # One sample a period: the blocks are consecutive, no samples need keeping, and the draws go
            # straight into out: σ n + 0 and σ n + step are the bits of (0 + σ n) + step below (but for a draw
            # of exactly -0.0 with a step of -0.0).
            if start != self._next:
                raise ValueError(f"block {start}…{stop} is not the next block (from {self._next}) of the stream")
            self._rng.standard_normal(out=out)
            out *= self._spec.noise_std
            split = min(max(self._step_from - start, 0), stop - start)
            out[:split] += 0.0
            out[split:] += self._step
            self._next = stop
            return
        d = out
        d[:] = 0.0
        if self._rng is not None and stop > start:
            per = self._spec.sample_steps
            first, last = start // per, (stop - 1) // per + 1
            end = self._first + len(self._samples)
            if first < self._first:
                raise ValueError(f"block {start}…{stop} goes back before sample {self._first}")
            if last > end:
                new = self._rng.standard_normal((last - end, 2))
                self._samples = np.concatenate([self._samples[first - self._first:], new])
                self._first = first
            d += self._spec.noise_std * self._samples[np.arange(start, stop) // per - self._first]
        d[max(self._step_from - start, 0):] += self._step


class DisturbanceTable(Lookahead):
    """d_k one step at a time (what a plant needs), in O(BLOCK) memory.

    Args:
        spec: The disturbance.
        dt: Control period.
    """

    def __init__(self, spec: DisturbanceSpec, dt: float) -> None:
        super().__init__(DisturbanceStream(spec, dt).block_into, 2)

    def at_step(self, k: int) -> NDArray[np.float64]:
        """d_k (k never decreasing by more than what the current block holds)."""
        return self._row(k)


def disturbance_sequence(spec: DisturbanceSpec, steps: int, dt: float) -> NDArray[np.float64]:
    """Return d_k for k = 0 … steps-1, held constant over each control period.

    Holding d on the control grid keeps the plant linear time-invariant within a
    period, so its RK4 step is one matrix product (see ``gyro_sim.core.plant.Propagator``).

    Args:
        spec: The disturbance.
        steps: Number of control periods.
        dt: Control period (non-dimensional).

    Returns:
        Array of shape (steps, 2).
    """
    return DisturbanceStream(spec, dt).block(0, steps)
