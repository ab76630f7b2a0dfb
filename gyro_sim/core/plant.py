"""Closed-form RK4 step of the gyroscope plant over one control period.

With the control u and disturbance d held over the period (zero-order hold), the
plant ẋ = A x + B (u + d), x = [q, q̇], is linear time-invariant. Classic RK4
applied to such a system is exactly the map x ← Φ x + Γ w with
Φ = Σ_{i≤4} (hA)^i/i! and Γ = h Σ_{i≤3} (hA)^i/(i+1)! B; we apply it as one
pre-computed matrix pair, ``substeps`` times per period.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import PlantParameters, Vector, matvec
from gyro_sim.core.rate_profile import RateTable


def state_matrices(plant: PlantParameters) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return A (4×4) and B (4×2) of ẋ = A x + B w for x = [x, y, ẋ, ẏ] ((N, 4, 4) for a batch).

    Eq. (6): q̈ = −(D + 2Ω) q̇ − K q + w with w = u + d.
    """
    batch = plant.stiffness.shape[:-2]
    a = np.zeros((*batch, 4, 4))
    a[..., :2, 2:] = np.eye(2)
    a[..., 2:, :2] = -plant.stiffness
    a[..., 2:, 2:] = -(plant.damping + 2.0 * plant.rate_matrix)
    b = np.zeros((*batch, 4, 2))
    b[..., 2:, :] = np.eye(2)
    return a, b


def rk4_matrices(
    plant: PlantParameters, dt: float, substeps: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (Φ, Γ) of RK4 with ``substeps`` steps of dt/substeps over one period."""
    a, b = state_matrices(plant)
    h = dt / substeps
    ha = h * a
    eye = np.eye(4)
    ha2 = ha @ ha
    ha3 = ha2 @ ha
    phi = eye + ha + ha2 / 2.0 + ha3 / 6.0 + ha3 @ ha / 24.0
    gamma = h * (eye + ha / 2.0 + ha2 / 6.0 + ha3 / 24.0) @ b
    phi_n, gamma_n = np.broadcast_to(eye, phi.shape), np.zeros(gamma.shape)
    for _ in range(substeps):
        phi_n, gamma_n = phi @ phi_n, phi @ gamma_n + gamma
    return phi_n, gamma_n


class Propagator:
    """Advances the plant state by one control period with u + d (and Ω_z) held.

    For a batch of N plants (matrices (N, 2, 2), Ω_z (N,)) the state is (N, 4) and the
    force (N, 2); every member gets the bits of its own single propagator.
    """

    def __init__(self, plant: PlantParameters, dt: float, substeps: int = 1,
                 rates: Vector | RateTable | None = None) -> None:
        """Pre-compute the RK4 matrices for ``plant`` and control period ``dt``.

        Args:
            plant: The true plant (its Ω_z is used while ``rates`` is None).
            dt: Control period.
            substeps: RK4 steps per control period.
            rates: Ω_z(t_k) per period for a time-varying rate: a ``RateTable`` (memory O(1) in the
                horizon) or an array ((N, steps) for a batch); the matrices are recomputed whenever
                it changes (~20 µs), so a constant stretch costs nothing.
        """
        self._plant, self._dt, self._substeps, self._rates = plant, dt, substeps, rates
        self._rate = plant.omega_z
        self.phi, self.gamma = rk4_matrices(plant, dt, substeps)

    def step(self, x: Vector, force: Vector, k: int = 0, rate: float | None = None) -> Vector:
        """Return x_{k+1} from x_k = [q, q̇] and the held force w = u + d.

        Ω_z is ``rate`` if given (a rate known only at run time), else ``rates[k]``, else the plant's.
        """
        rates = self._rates
        if rate is None and rates is not None:
            self._retune(rates.at_step(k) if isinstance(rates, RateTable) else rates[..., k])
        elif rate is not None:
            self._retune(rate)
        return matvec(self.phi, x) + matvec(self.gamma, force)

    def _retune(self, rate: float | Vector) -> None:
        if np.ndim(rate) == 0:
            if rate == self._rate:
                return
            rate = float(rate)
        elif np.array_equal(rate, self._rate):
            return
        self._rate = rate
        self.phi, self.gamma = rk4_matrices(replace(self._plant, omega_z=rate), self._dt, self._substeps)
