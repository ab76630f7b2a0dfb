"""A physical drift source: the device temperature wanders and moves the springs and the couplings.

The temperature offset ΔT(t) is a first-order Gauss–Markov process (a packaged die exchanging
heat with a fluctuating environment): dΔT = −ΔT/τ dt + σ √(2/τ) dW, stationary std σ, started
from its stationary distribution. It is sampled every ``DRIFT_PERIODS`` control periods (1 ms of
physical time on the paper's grid) by its exact discretisation ΔT_{j+1} = a ΔT_j + σ √(1 − a²) z_j,
a = e^{−Δ/τ}, and held in between. Each period the true plant is

    k_xx, k_yy ← k (1 + c_k ΔT),   k_xy ← k_xy (1 + c_q ΔT),   d_xy ← d_xy (1 + c_d ΔT)

with relative coefficients c [1/K]: c_k = 2·TCF (the frequency's temperature coefficient; silicon
≈ −30 ppm/K), c_q the quadrature coupling's (stress), c_d the damping coupling's. The thermal
noise's covariance is kept at the mean plant (ΔT moves it by |c_d ΔT| relative, ~1e-4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import inline_kernel
from gyro_sim.core.lookahead import Lookahead
from gyro_sim.core.model import Matrix

DRIFT_PERIODS = 1000
"""Control periods between two samples of ΔT (held in between)."""


@dataclass(frozen=True)
class DriftSpec:
    """The temperature drift of one run.

    Attributes:
        temperature_std: σ of ΔT [K] (> 0).
        time_constant: τ of ΔT [s of physical time].
        coefficients: (c_k, c_q, c_d) [1/K]: relative change per kelvin of k_xx and k_yy, of k_xy, of d_xy.
        sample_time: Δ, the time between samples of ΔT [s of physical time].
        seed: Seed of the draws (the child stream 2 of ``disturbance.seed``).
    """

    temperature_std: float
    time_constant: float
    coefficients: tuple[float, float, float]
    sample_time: float
    seed: int

    @property
    def decay(self) -> float:
        """The decay a = e^{−Δ/τ} of ΔT between two samples."""
        return float(np.exp(-self.sample_time / self.time_constant))

    @property
    def array(self) -> NDArray[np.float64]:
        """(c_k, c_q, c_d) as the kernels take them."""
        return np.array(self.coefficients, dtype=np.float64)


class DriftStream:
    """ΔT of each control period, in consecutive blocks: the same bits as one whole sequence.

    Args:
        spec: The drift.
    """

    def __init__(self, spec: DriftSpec) -> None:
        self._spec = spec
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(spec.seed, spawn_key=(2,))))
        self._value = spec.temperature_std * float(self._rng.standard_normal())  # stationary start
        self._sample = 0  # index of the sample self._value holds
        self._next = 0

    def block_into(self, start: int, stop: int, out: NDArray[np.float64]) -> None:
        """Write ΔT [K] of periods start … stop − 1 into ``out`` (consecutive blocks)."""
        if start != self._next:
            raise ValueError(f"block {start}…{stop} is not the next block (from {self._next}) of the stream")
        spec = self._spec
        a = spec.decay
        kick = spec.temperature_std * np.sqrt(1.0 - a * a)
        last = (stop - 1) // DRIFT_PERIODS if stop > start else self._sample
        if last > self._sample:
            z = self._rng.standard_normal(last - self._sample)
            values = np.empty(len(z) + 1)
            values[0] = self._value
            for j, zj in enumerate(z):  # sequential: the recursion is the process
                values[j + 1] = a * values[j] + kick * zj
        else:
            values = np.array([self._value])
        samples = np.arange(start, stop) // DRIFT_PERIODS - self._sample
        out[:] = values[samples]
        self._value, self._sample, self._next = float(values[-1]), last, stop


class DriftTable(Lookahead):
    """ΔT one period at a time (a plant node's view of ``DriftStream``)."""

    def __init__(self, spec: DriftSpec) -> None:
        super().__init__(DriftStream(spec).block_into)

    def at_step(self, k: int) -> float:
        """ΔT [K] of period k (k consecutive from 0)."""
        return float(self._row(k))


@inline_kernel
def drifted(damping: NDArray[np.float64], stiffness: NDArray[np.float64], coefficients: NDArray[np.float64],
            offset: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(D, K) of the plant at the temperature offset ``offset`` [K] (module docstring)."""
    d, k = damping.copy(), stiffness.copy()
    spring, coupling = 1.0 + coefficients[0] * offset, 1.0 + coefficients[1] * offset
    k[0, 0] *= spring
    k[1, 1] *= spring
    k[0, 1] *= coupling
    k[1, 0] *= coupling
    damping_coupling = 1.0 + coefficients[2] * offset
    d[0, 1] *= damping_coupling
    d[1, 0] *= damping_coupling
    return d, k


def drifted_matrices(damping: Matrix, stiffness: Matrix, coefficients: NDArray[np.float64],
                     offset: float) -> tuple[Matrix, Matrix]:
    """``drifted`` from Python (for tests and analysis)."""
    d, k = drifted(np.ascontiguousarray(damping, dtype=np.float64), np.ascontiguousarray(stiffness, dtype=np.float64),
                   np.ascontiguousarray(coefficients, dtype=np.float64), float(offset))
    return d, k
