"""The actuator: the force a loop commands reaches the proof mass through a DAC and a noisy drive voltage.

A DAC of ``bits`` over ±``full_scale`` [N] rounds each period's force (two's complement; a clipped period
is counted), and the drive voltage's noise multiplies it: F = F_q (1 + n), n white of one-sided ASD
``noise`` [1/√Hz] (δF/F = 2δV/V for an electrostatic drive). The loops know F_q (the DAC's input), not n.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_sim.core.draws import NormalStream
from gyro_sim.core.model import PhysicalParameters
from gyro_sim.core.readout import quantiser


@dataclass(frozen=True)
class Actuator:
    """The actuator of one run.

    Attributes:
        bits: The DAC's resolution (0: none).
        full_scale: The DAC's range ±full_scale [N].
        noise: The fractional force noise's one-sided ASD [1/√Hz] (0: none).
        seed: Seed of the draws (the child stream 4 of ``disturbance.seed``).
    """

    bits: int
    full_scale: float
    noise: float
    seed: int

    def lsb(self, physical: PhysicalParameters) -> float:
        """One LSB in the model's force units (per mass, q0·ω0²); 0 without a DAC."""
        return quantiser(self.bits, self.full_scale)[0] / (physical.mass * physical.q0 * physical.omega0**2)

    def sigma(self, physical: PhysicalParameters, dt: float) -> float:
        """The fractional noise's std a period: noise·√(f_s/2), f_s = ω0/dt the control rate [Hz]."""
        return float(self.noise * np.sqrt(physical.omega0 / dt / 2.0))

    def force_psd(self, mean_square: np.ndarray, physical: PhysicalParameters) -> np.ndarray:
        """The two-sided force noise PSD per mass (2×2, the model's units) of a force of ``mean_square`` ⟨u_i²⟩.

        (noise²/2)·⟨u_i²⟩ per axis, time in 1/ω0: ×ω0. Multiplicative noise is white on average; the drive
        lines of the two axes differ, so each axis's noise is incoherent with the other's Coriolis signal.
        """
        return np.diag(self.noise**2 / 2.0 * np.asarray(mean_square, dtype=float) * physical.omega0)


class ActuatorStream(NormalStream):
    """The drive voltage's standard normals, 2 a period (child stream 4 of the seed), in consecutive blocks.

    Args:
        seed: ``Actuator.seed``.
    """

    def __init__(self, seed: int) -> None:
        super().__init__(seed, 4)
