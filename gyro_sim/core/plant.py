"""Closed-form RK4 step of the gyroscope plant over one control period.

With the control u and disturbance d held over the period (zero-order hold), the
plant ẋ = A x + B (u + d), x = [q, q̇], is linear time-invariant. Classic RK4
applied to such a system is exactly the map x ← Φ x + Γ w with
Φ = Σ_{i≤4} (hA)^i/i! and Γ = h Σ_{i≤3} (hA)^i/(i+1)! B; we apply it as one
pre-computed matrix pair, ``substeps`` times per period.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import State, fma, inline_kernel, kernel, matmul
from gyro_sim.core.drift import DriftTable, drifted
from gyro_sim.core.model import Matrix, PlantParameters, Vector
from gyro_sim.core.rate_profile import RateTable


@kernel
def state_matrix(damping: NDArray[np.float64], stiffness: NDArray[np.float64],
                 omega_z: float) -> NDArray[np.float64]:
    """A (4×4) of ẋ = A x + B w for x = [x, y, ẋ, ẏ], B = [0; I] (eq. (6): q̈ = −(D + 2Ω) q̇ − K q + w)."""
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    two_omega = 2.0 * omega_z
    coriolis = ((damping[0, 0] + 0.0, damping[0, 1] + 2.0 * -omega_z),
                (damping[1, 0] + two_omega, damping[1, 1] + 0.0))
    for i in range(2):
        for j in range(2):
            a[2 + i, j] = -stiffness[i, j]
            a[2 + i, 2 + j] = -coriolis[i][j]
    return a


@kernel
def rk4(damping: NDArray[np.float64], stiffness: NDArray[np.float64], omega_z: float, dt: float,
        substeps: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(Φ, Γ) of RK4 with ``substeps`` steps of dt/substeps over one period (Γ is 4×2)."""
    h = dt / substeps
    ha = h * state_matrix(damping, stiffness, omega_z)
    ha2 = matmul(ha, ha)
    ha3 = matmul(ha2, ha)
    ha4 = matmul(ha3, ha)
    b = np.zeros((4, 2))
    b[2, 0] = b[3, 1] = 1.0
    phi = np.empty((4, 4))
    series = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            eye = 1.0 if i == j else 0.0
            phi[i, j] = eye + ha[i, j] + ha2[i, j] / 2.0 + ha3[i, j] / 6.0 + ha4[i, j] / 24.0
            series[i, j] = h * (eye + ha[i, j] / 2.0 + ha2[i, j] / 6.0 + ha3[i, j] / 24.0)
    gamma = matmul(series, b)
    phi_n, gamma_n = np.eye(4), np.zeros((4, 2))
    for _ in range(substeps):
        phi_n, gamma_n = matmul(phi, phi_n), matmul(phi, gamma_n) + gamma
    return phi_n, gamma_n


@inline_kernel
def propagate(phi: NDArray[np.float64], gamma: NDArray[np.float64], x: State, w0: float, w1: float) -> State:
    """x_{k+1} = Φ x_k + Γ w with the force w = (w0, w1) held over the period."""
    x0, x1, x2, x3 = x
    return (((phi[0, 0] * x0 + phi[0, 2] * x2) + (phi[0, 1] * x1 + phi[0, 3] * x3))
            + fma(gamma[0, 0], w0, gamma[0, 1] * w1),
            ((phi[1, 0] * x0 + phi[1, 2] * x2) + (phi[1, 1] * x1 + phi[1, 3] * x3))
            + fma(gamma[1, 0], w0, gamma[1, 1] * w1),
            ((phi[2, 0] * x0 + phi[2, 2] * x2) + (phi[2, 1] * x1 + phi[2, 3] * x3))
            + fma(gamma[2, 0], w0, gamma[2, 1] * w1),
            ((phi[3, 0] * x0 + phi[3, 2] * x2) + (phi[3, 1] * x1 + phi[3, 3] * x3))
            + fma(gamma[3, 0], w0, gamma[3, 1] * w1))


@inline_kernel
def true_acceleration(damping: NDArray[np.float64], stiffness: NDArray[np.float64], omega_z: float, x: State,
                      force: tuple[float, float]) -> tuple[float, float]:
    """q̈ of the true plant at x under ``force`` (its drift and d_k left out: they change q̈ by < 1e-3)."""
    cxy, cyx = damping[0, 1] - 2.0 * omega_z, damping[1, 0] + 2.0 * omega_z
    ax = force[0] - (damping[0, 0] * x[2] + cxy * x[3]) - (stiffness[0, 0] * x[0] + stiffness[0, 1] * x[1])
    ay = force[1] - (cyx * x[2] + damping[1, 1] * x[3]) - (stiffness[1, 0] * x[0] + stiffness[1, 1] * x[1])
    return ax, ay


@kernel
def plant_matrices(damping: NDArray[np.float64], stiffness: NDArray[np.float64], coefficients: NDArray[np.float64],
                   offset: float, drifting: bool, omega_z: float, dt: float,
                   substeps: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(Φ, Γ) of ``rk4`` for the plant at Ω_z and, if ``drifting``, at the temperature offset [K]."""
    if drifting:
        d, k = drifted(damping, stiffness, coefficients, offset)
        return rk4(d, k, omega_z, dt, substeps)
    return rk4(damping, stiffness, omega_z, dt, substeps)


@inline_kernel
def thermal_kick(x: State, factor: NDArray[np.float64], z0: float, z1: float,
                 z2: float, z3: float) -> State:
    """X + L z: the thermal noise of one period (``gyro_sim.core.thermal``; L lower triangular 4×4)."""
    return (x[0] + factor[0, 0] * z0,
            x[1] + (factor[1, 0] * z0 + factor[1, 1] * z1),
            x[2] + ((factor[2, 0] * z0 + factor[2, 1] * z1) + factor[2, 2] * z2),
            x[3] + (((factor[3, 0] * z0 + factor[3, 1] * z1) + factor[3, 2] * z2) + factor[3, 3] * z3))


@inline_kernel
def plant_step(phi: NDArray[np.float64], gamma: NDArray[np.float64], x: NDArray[np.float64],
               w0: float, w1: float, factor: NDArray[np.float64], z: NDArray[np.float64],
               out: NDArray[np.float64]) -> None:
    """Write ``propagate`` of the array x into out (which may be x), plus L z if z is not empty."""
    xs = propagate(phi, gamma, (x[0], x[1], x[2], x[3]), w0, w1)
    if z.shape[0] > 0:
        xs = thermal_kick(xs, factor, z[0], z[1], z[2], z[3])
    out[0], out[1], out[2], out[3] = xs


def state_matrices(plant: PlantParameters) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return A (4×4) and B (4×2) of ẋ = A x + B w for one plant (``state_matrix``)."""
    b = np.zeros((4, 2))
    b[2, 0] = b[3, 1] = 1.0
    a = state_matrix(np.ascontiguousarray(plant.damping, dtype=np.float64),
                     np.ascontiguousarray(plant.stiffness, dtype=np.float64), float(plant.omega_z))
    return a, b


def rk4_matrices(plant: PlantParameters, dt: float, substeps: int = 1) -> tuple[NDArray[np.float64],
                                                                               NDArray[np.float64]]:
    """Return (Φ, Γ) of ``rk4`` for one plant."""
    phi, gamma = rk4(np.ascontiguousarray(plant.damping, dtype=np.float64),
                     np.ascontiguousarray(plant.stiffness, dtype=np.float64), float(plant.omega_z), dt, substeps)
    return phi, gamma


_NO_DRAWS = np.empty(0)


class Propagator:
    """Advances one plant's state by one control period with u + d (and Ω_z) held.

    Args:
        plant: The true plant (its Ω_z is used while ``rates`` is None).
        dt: Control period.
        substeps: RK4 steps per control period.
        rates: Ω_z(t_k) per period for a time-varying rate (O(1) memory in the horizon); the
            matrices are recomputed whenever it changes (~1 µs), so a constant stretch costs nothing.
        factor: L of the plant's ``ThermalNoise`` (used by a ``step`` given its draws).
        drift: ΔT(t_k) of a temperature drift (``gyro_sim.core.drift``), with its ``drift_coefficients``;
            the matrices are recomputed whenever it or the rate changes.
    """

    def __init__(self, plant: PlantParameters, dt: float, substeps: int = 1, rates: RateTable | None = None,
                 factor: Matrix | None = None, drift: DriftTable | None = None,
                 drift_coefficients: NDArray[np.float64] | None = None) -> None:
        self._damping = np.ascontiguousarray(plant.damping, dtype=np.float64)
        self._stiffness = np.ascontiguousarray(plant.stiffness, dtype=np.float64)
        self._dt, self._substeps, self._rates = dt, substeps, rates
        self._rate = float(plant.omega_z)
        self.phi, self.gamma = rk4(self._damping, self._stiffness, self._rate, dt, substeps)
        self.factor = np.zeros((4, 4)) if factor is None else np.ascontiguousarray(factor, dtype=np.float64)
        self._drift = drift
        self._coefficients = np.zeros(3) if drift_coefficients is None else np.asarray(drift_coefficients, dtype=float)
        self._offset = 0.0

    @property
    def rate(self) -> float:
        """Ω_z of the matrices in use: the last period's (the plant's own before the first step)."""
        return self._rate

    @property
    def damping(self) -> NDArray[np.float64]:
        """The true plant's D (without the drift)."""
        return self._damping

    @property
    def stiffness(self) -> NDArray[np.float64]:
        """The true plant's K (without the drift)."""
        return self._stiffness

    def step(self, x: Vector, force: Vector, k: int = 0, rate: float | None = None,
             thermal: Vector | None = None) -> Vector:
        """Return x_{k+1} from x_k = [q, q̇] and the held force w = u + d.

        Ω_z is ``rate`` if given (a rate known only at run time), else ``rates[k]``, else the plant's.
        ``thermal`` is the period's z_k (four normals) of the plant's ``ThermalNoise``, if any.
        """
        if rate is None and self._rates is not None:
            rate = self._rates.at_step(k)
        changed = False
        if rate is not None and rate != self._rate:
            self._rate, changed = float(rate), True
        if self._drift is not None:
            offset = self._drift.at_step(k)
            if offset != self._offset:
                self._offset, changed = offset, True
        if changed:
            self.phi, self.gamma = plant_matrices(self._damping, self._stiffness, self._coefficients, self._offset,
                                                  self._drift is not None, self._rate, self._dt, self._substeps)
        out = np.empty(4)
        z = _NO_DRAWS if thermal is None else thermal
        plant_step(self.phi, self.gamma, x, float(force[0]), float(force[1]), self.factor, z, out)
        return out
