"""A physical drift source: the device temperature wanders and moves the springs and the couplings.

The temperature offset ΔT(t) is a first-order Gauss–Markov process (a packaged die exchanging
heat with a fluctuating environment): dΔT = −ΔT/τ dt + σ √(2/τ) dW, stationary std σ, started
from its stationary distribution. It is sampled every ``DRIFT_PERIODS`` control periods (1 ms of
physical time on the paper's grid) by its exact discretisation ΔT_{j+1} = a ΔT_j + σ √(1 − a²) z_j,
a = e^{−Δ/τ}, and held in between.

That ΔT jumps by ~σ√(2Δ/τ) every sample, independent jumps, which act on K as white noise on the
rate. A die's temperature is smooth on that scale: with a thermal time τ_th > 0 the environment e
is the Gauss–Markov process and the die follows it through a first-order low-pass,
dΔT = (e − ΔT)/τ_th dt. The pair (e, ΔT) is sampled by its exact discretisation (``smooth_drift``),
ΔT keeps its stationary std σ (e's is σ√(1 + τ_th/τ)), and its steps between samples are the
smooth process's increments, ~σΔ/√(τ·τ_th) and correlated over τ_th: no white part. Each period the
true plant is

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
from gyro_sim.core.draws import generator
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
        thermal_time: τ_th, the die's thermal low-pass [s]; 0: ΔT is the Gauss–Markov process itself.
    """

    temperature_std: float
    time_constant: float
    coefficients: tuple[float, float, float]
    sample_time: float
    seed: int
    thermal_time: float = 0.0

    @property
    def decay(self) -> float:
        """The decay a = e^{−Δ/τ} of ΔT between two samples."""
        return float(np.exp(-self.sample_time / self.time_constant))

    @property
    def array(self) -> NDArray[np.float64]:
        """(c_k, c_q, c_d) as the kernels take them."""
        return np.array(self.coefficients, dtype=np.float64)


def smooth_drift(spec: DriftSpec) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(F, L, L_0) of the sampled pair s = (e, ΔT): s_{j+1} = F s_j + L z_j, s_0 = L_0 z (z standard normals).

    F = e^{AΔ} for A = [[−1/τ, 0], [1/τ_th, −1/τ_th]]; the stationary covariance is
    P = σ²·[[1 + τ_th/τ, 1], [1, 1]], and L L' = P − F P F' (what keeps it stationary), L_0 L_0' = P.
    """
    tau, tau_th, delta, sigma = spec.time_constant, spec.thermal_time, spec.sample_time, spec.temperature_std
    a, b = np.exp(-delta / tau), np.exp(-delta / tau_th)
    # ΔT's response to e: (a − b)·τ/(τ − τ_th), or its limit (Δ/τ)·a at τ = τ_th
    c = (a - b) * tau / (tau - tau_th) if abs(tau - tau_th) > 1e-9 * tau else delta / tau * a
    f = np.array([[a, 0.0], [c, b]])
    p = sigma**2 * np.array([[1.0 + tau_th / tau, 1.0], [1.0, 1.0]])
    return f, _cholesky2(p - f @ p @ f.T), _cholesky2(p)


def _cholesky2(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """The lower Cholesky factor of a 2×2 covariance (rounding below zero read as zero)."""
    l00 = np.sqrt(max(m[0, 0], 0.0))
    l10 = m[1, 0] / l00 if l00 > 0.0 else 0.0
    return np.array([[l00, 0.0], [l10, np.sqrt(max(m[1, 1] - l10 * l10, 0.0))]])


class DriftStream:
    """ΔT of each control period, in consecutive blocks: the same bits as one whole sequence.

    Args:
        spec: The drift.
    """

    def __init__(self, spec: DriftSpec) -> None:
        self._spec = spec
        self._rng = generator(spec.seed, 2)
        self._smooth = smooth_drift(spec) if spec.thermal_time > 0.0 else None
        if self._smooth is None:
            self._value = spec.temperature_std * float(self._rng.standard_normal())  # stationary start
            self._environment = 0.0
        else:
            self._environment, self._value = self._smooth[2] @ self._rng.standard_normal(2)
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
        if last > self._sample and self._smooth is not None:
            values = self._smooth_samples(last - self._sample)
        elif last > self._sample:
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

    def _smooth_samples(self, count: int) -> NDArray[np.float64]:
        """ΔT at the held sample and the ``count`` next of the pair (e, ΔT) (``smooth_drift``)."""
        assert self._smooth is not None
        f, factor, _ = self._smooth
        z = self._rng.standard_normal((count, 2)) @ factor.T
        values = np.empty(count + 1)
        e, t = self._environment, self._value
        values[0] = t
        for j in range(count):  # sequential: the recursion is the process
            e, t = f[0, 0] * e + z[j, 0], f[1, 0] * e + f[1, 1] * t + z[j, 1]
            values[j + 1] = t
        self._environment = e
        return values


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
