"""Seeded external disturbances d(t) on the control grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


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
    d = np.zeros((steps, 2))
    if spec.noise_std != 0.0:
        samples = -(-steps // spec.sample_steps)
        noise = np.random.default_rng(spec.seed).standard_normal((samples, 2))
        d += spec.noise_std * np.repeat(noise, spec.sample_steps, axis=0)[:steps]
    d[spec.step_index(dt):] += np.asarray(spec.step_amplitude, dtype=float)
    return d
