"""Thermomechanical noise of the proof mass and the angular-rate limit it sets.

The fluctuation–dissipation theorem gives a damping matrix d [N·s/m] at temperature T a
white force noise of two-sided PSD S_f = 2·k_B·T·d [N²/Hz] (one-sided 4·k_B·T·d), the
off-diagonal d_xy included. In the model's units (force per mass in q0·ω0², time in 1/ω0)
that is S = 2·k_B·T·D / (m·q0²·ω0²) with D = d/(m·ω0).

Continuous white noise is not held over a period: its exact discretisation adds to each
step x_{k+1} = Φ x_k + Γ u_k a Gaussian w_k with the full-rank 4×4 covariance
Q = ∫_0^h e^{As} B S Bᵀ e^{Aᵀs} ds on position and velocity. The plant draws w_k = L z_k
(L the Cholesky factor of Q, z_k four standard normals a step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.draws import NormalStream
from gyro_sim.core.lookahead import Lookahead
from gyro_sim.core.model import Matrix, PhysicalParameters, PlantParameters
from gyro_sim.core.plant import state_matrices

BOLTZMANN = 1.380649e-23
"""k_B [J/K] (exact, SI 2019)."""

NODES = 12
"""Gauss–Legendre nodes of the covariance integral: ‖A h‖ < 1 makes it exact to rounding."""


def expm(a: Matrix) -> Matrix:
    """e^A by scaling and squaring a 20-term Taylor series (relative error ~1e-15 for small ‖A‖·2^-s)."""
    norm = float(np.abs(a).sum(axis=0).max())
    squarings = max(0, int(np.ceil(np.log2(norm))) + 4) if norm > 0.0 else 0
    scaled = a / 2.0**squarings
    term = np.eye(len(a))
    total = term.copy()
    for n in range(1, 21):
        term = term @ scaled / n
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def force_psd(plant: PlantParameters, physical: PhysicalParameters, temperature: float) -> Matrix:
    """Two-sided PSD 2·k_B·T·D of the thermal force per mass, in the model's units (2×2).

    Args:
        plant: The true plant (its damping D is the one that dissipates).
        physical: Mass m [kg], q0 [m] and ω0 [rad/s] of the units.
        temperature: T [K].
    """
    scale = 2.0 * BOLTZMANN * temperature / (physical.mass * physical.q0**2 * physical.omega0**2)
    psd: Matrix = scale * np.asarray(plant.damping, dtype=np.float64)
    return psd


def state_noise_covariance(a: Matrix, b: Matrix, psd: Matrix, h: float) -> Matrix:
    """Q = ∫_0^h e^{As} B S Bᵀ e^{Aᵀs} ds: the covariance white force noise adds over one period."""
    nodes, weights = np.polynomial.legendre.leggauss(NODES)
    source = b @ psd @ b.T
    q = np.zeros((len(a), len(a)))
    for s, w in zip(0.5 * h * (nodes + 1.0), 0.5 * h * weights, strict=True):
        e = expm(a * s)
        q += w * (e @ source @ e.T)
    covariance: Matrix = 0.5 * (q + q.T)
    return covariance


@dataclass(frozen=True)
class ThermalNoise:
    """The thermal force noise of one plant on one control grid.

    Attributes:
        temperature: T [K] (> 0).
        psd: Two-sided force PSD per mass 2·k_B·T·D in the model's units (2×2).
        factor: Lower Cholesky factor L of the period's state covariance Q (4×4): w_k = L z_k.
        seed: Seed of the generator of z_k (the child stream 1 of this seed, so that it never
            repeats the draws of the paper's disturbance with the same seed).
    """

    temperature: float
    psd: Matrix
    factor: Matrix
    seed: int

    @classmethod
    def of(cls, plant: PlantParameters, physical: PhysicalParameters, temperature: float, dt: float,
           seed: int) -> ThermalNoise:
        """The noise of ``plant`` at ``temperature`` over periods dt (Q at the plant's Ω_z).

        Q depends on Ω_z only through A over one period: a changing rate moves it by
        ~2·|ΔΩ_z|·h relative (< 1e-4 for |ΔΩ_z| ≤ 50 rad/s), so Q is computed once.
        """
        psd = force_psd(plant, physical, temperature)
        a, b = state_matrices(plant)
        factor = np.linalg.cholesky(state_noise_covariance(a, b, psd, dt))
        return cls(temperature, psd, np.ascontiguousarray(factor), seed)


class ThermalStream(NormalStream):
    """z_k (4 standard normals a period, child stream 1 of the seed) in consecutive blocks.

    Args:
        seed: ``ThermalNoise.seed``.
    """

    def __init__(self, seed: int) -> None:
        super().__init__(seed, 1)


class ThermalTable(Lookahead):
    """z_k one period at a time (what a plant node needs).

    Args:
        seed: ``ThermalNoise.seed``.
    """

    def __init__(self, seed: int) -> None:
        super().__init__(ThermalStream(seed).block_into, 4)

    def at_step(self, k: int) -> NDArray[np.float64]:
        """z_k (k consecutive from 0)."""
        return self._row(k)


def equivalent_temperature(noise_std: float, hold_time: float, plant: PlantParameters,
                           physical: PhysicalParameters) -> float:
    """The temperature [K] whose thermal force equals a held randn force on the x axis.

    A force of std ``noise_std``·F0 held over ``hold_time`` (non-dimensional) has the two-sided
    low-frequency PSD noise_std²·hold_time in the model's units; 2·k_B·T·D_xx matches it at this T.
    """
    per_kelvin = force_psd(plant, physical, 1.0)[0, 0]
    return noise_std**2 * hold_time / per_kelvin if per_kelvin > 0.0 else float("inf")


def arw_limit(amplitude: NDArray[np.float64], frequency: NDArray[np.float64], phase: NDArray[np.float64],
              psd: Matrix, physical: PhysicalParameters) -> float:
    """The angular random walk limit N [rad/√s] of a drive q = A cos(ωt + φ) under white force noise.

    With the full state known and force noise of PSD S, the Fisher information rate on Ω_z is
    the time mean of gᵀ S⁻¹ g for g = ∂f/∂Ω_z = 2·m·[ẏ, −ẋ] (the Coriolis force −2·m·Ω q̇),
    so N = 1/√(4·m²·(⟨ẏ²⟩ S⁻¹_xx − 2⟨ẋẏ⟩ S⁻¹_xy + ⟨ẋ²⟩ S⁻¹_yy)) and σ_Ω(τ) = N/√τ.

    Args:
        amplitude: [A1, A2] (units of q0).
        frequency: [ω1, ω2] (units of ω0).
        phase: [φ1, φ2] [rad].
        psd: Two-sided force PSD per mass in the model's units (``force_psd``; 2×2).
        physical: m, q0 and ω0 of the units.

    Returns:
        N in rad/√s of physical time (inf if the drive carries no information).
    """
    m, q0, omega0 = physical.mass, physical.q0, physical.omega0
    force = psd * (m * q0 * omega0**2) ** 2 / omega0  # [N²/Hz]
    v = np.asarray(amplitude, dtype=np.float64) * q0 * np.asarray(frequency, dtype=np.float64) * omega0  # [m/s]
    mean_xx, mean_yy = v[0] ** 2 / 2.0, v[1] ** 2 / 2.0
    # ⟨ẋẏ⟩: zero for two frequencies, cos(φ1 − φ2)/2 of the product for one
    mean_xy = v[0] * v[1] * np.cos(phase[0] - phase[1]) / 2.0 if frequency[0] == frequency[1] else 0.0
    inverse = np.linalg.inv(force)
    rate = 4.0 * m * m * (mean_yy * inverse[0, 0] - 2.0 * mean_xy * inverse[0, 1] + mean_xx * inverse[1, 1])
    return float(1.0 / np.sqrt(rate)) if rate > 0.0 else float("inf")


DEG_PER_ROOT_HOUR = 180.0 / np.pi * 60.0
"""1 rad/√s in °/√h."""
