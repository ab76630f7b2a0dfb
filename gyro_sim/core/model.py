"""Plant model of a z-axis MEMS vibratory gyroscope, eq. (2)-(6) of the paper.

All matrices are non-dimensional: damping ``D = d/(m ω0)``, stiffness
``K = k/(m ω0²)``, angular rate ``Ω_z ← Ω_z/ω0``, time ``← ω0 t`` and length
``← q/q0``. One non-dimensional time unit is ``1/ω0`` of physical time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Matrix = NDArray[np.float64]
"""A 2-D float array (a 2×2 matrix, or a trajectory of shape (N, n))."""
Vector = NDArray[np.float64]
"""A 1-D float array (e.g. q = [x, y]); in a batch, one row per member (shape (N, 2))."""
Scalar = float | NDArray[np.float64]
"""A float, or in a batch one value per member (shape (N,) or broadcastable)."""

@dataclass(frozen=True)
class PhysicalParameters:
    """Lumped physical parameters of the gyroscope (section 5 of the paper).

    Attributes:
        mass: Proof mass m [kg].
        k_xx: Spring coefficient of the x axis [N/m].
        k_yy: Spring coefficient of the y axis [N/m].
        k_xy: Coupling spring coefficient (quadrature error) [N/m].
        d_xx: Damping coefficient of the x axis [N·s/m].
        d_yy: Damping coefficient of the y axis [N·s/m].
        d_xy: Coupling damping coefficient [N·s/m].
        q0: Reference length [m].
        omega0: Reference frequency ω0 [rad/s].
        omega_z: Angular rate of the frame about z [rad/s].
    """

    mass: float = 1.8e-7
    k_xx: float = 63.955
    k_yy: float = 95.92
    k_xy: float = 12.776
    d_xx: float = 1.8e-6
    d_yy: float = 1.8e-6
    d_xy: float = 3.6e-7
    q0: float = 1e-6
    omega0: float = 1000.0
    omega_z: float = 10.0


@dataclass(frozen=True)
class PlantParameters:
    """Non-dimensional plant matrices of eq. (6).

    Attributes:
        damping: Symmetric damping matrix D (2×2, non-dimensional).
        stiffness: Symmetric stiffness matrix K (2×2, non-dimensional).
        omega_z: Angular rate Ω_z in units of ω0 (non-dimensional).
        disturbance: A constant external force d̄ [d_x, d_y] (non-dimensional) in the model,
            q̈ + (D + 2Ω) q̇ + K q = u + d̄, as an estimator may estimate it; None if not modelled.
    """

    damping: Matrix
    stiffness: Matrix
    omega_z: Scalar
    disturbance: Vector | None = None

    @property
    def rate_matrix(self) -> Matrix:
        """The skew matrix Ω = [[0, −Ω_z], [Ω_z, 0]]."""
        return rate_matrix(self.omega_z)


def rate_matrix(omega_z: Scalar) -> Matrix:
    """Return the skew-symmetric angular-rate matrix Ω of eq. (4) (shape (N, 2, 2) for N rates)."""
    if np.ndim(omega_z) == 0:
        return np.array([[0.0, -omega_z], [omega_z, 0.0]])
    w = np.asarray(omega_z, dtype=np.float64)
    m = np.zeros((*w.shape, 2, 2))
    m[..., 0, 1], m[..., 1, 0] = -w, w
    return m


def nondimensionalize(p: PhysicalParameters) -> PlantParameters:
    """Convert physical parameters to the non-dimensional matrices of eq. (3).

    Args:
        p: Physical parameters in SI units.

    Returns:
        D = d/(m ω0), K = k/(m ω0²), Ω_z/ω0.
    """
    d_scale = p.mass * p.omega0
    k_scale = p.mass * p.omega0**2
    damping = np.array([[p.d_xx, p.d_xy], [p.d_xy, p.d_yy]]) / d_scale
    stiffness = np.array([[p.k_xx, p.k_xy], [p.k_xy, p.k_yy]]) / k_scale
    return PlantParameters(damping, stiffness, p.omega_z / p.omega0)


VARIATION_ENTRIES: tuple[str, ...] = ("k_xx", "k_yy", "k_xy", "d_xx", "d_yy", "d_xy")
"""Plant coefficients that can each be varied on their own (``variation.k_xx`` …)."""


def with_variation(
    nominal: PlantParameters, spring: float, damping: float, coupling: float,
    entries: Mapping[str, float] | None = None,
) -> PlantParameters:
    """Return the plant with relative parameter variations (the paper's ±20 %).

    Args:
        nominal: Nominal plant D0, K0, Ω0.
        spring: Relative change of k_xx and k_yy (0.2 is +20 %).
        damping: Relative change of d_xx and d_yy.
        coupling: Relative change of the coupling terms k_xy and d_xy.
        entries: Further relative change of single coefficients (names of ``VARIATION_ENTRIES``),
            added to the group's: k_xx changes by ``spring + entries["k_xx"]``.

    Returns:
        The plant's true parameters; Ω_z is unchanged (it is the quantity to estimate).
    """
    e = {name: 0.0 for name in VARIATION_ENTRIES} | dict(entries or {})

    def factor(diagonal: float, first: str, second: str, off: str) -> Matrix:
        return np.array([[1.0 + diagonal + e[first], 1.0 + coupling + e[off]],
                         [1.0 + coupling + e[off], 1.0 + diagonal + e[second]]])

    d = nominal.damping * factor(damping, "d_xx", "d_yy", "d_xy")
    k = nominal.stiffness * factor(spring, "k_xx", "k_yy", "k_xy")
    return PlantParameters(d, k, nominal.omega_z)


ESTIMATE_NAMES: tuple[str, ...] = ("D_xx", "D_xy", "D_yy", "K_xx", "K_xy", "K_yy", "Omega_z", "d_x", "d_y")
"""Names of the independent entries of (D, K, Ω_z, d̄), in message order."""
OMEGA_INDEX = 6
"""Index of Ω_z in ``ESTIMATE_NAMES``."""
DAMPING_COUPLING_INDEX = 1
"""Index of D_xy in ``ESTIMATE_NAMES``."""
NO_STDDEV = -1.0
"""The 1σ an estimator without uncertainty (the gradient law) reports: "not available" (as REP 145's −1)."""


def to_vector(p: PlantParameters) -> list[float]:
    """Flatten (D, K, Ω_z, d̄) to the values named by ``ESTIMATE_NAMES`` (d̄ = 0 if not modelled)."""
    d, k, f = p.damping, p.stiffness, p.disturbance
    return [d[0, 0], d[0, 1], d[1, 1], k[0, 0], k[0, 1], k[1, 1], p.omega_z,
            0.0 if f is None else f[0], 0.0 if f is None else f[1]]


def from_vector(v: Sequence[float] | Vector) -> PlantParameters:
    """Inverse of ``to_vector``: exact, so a round trip over a message changes no bit.

    d̄ = (0, 0) (or absent, 7 values) becomes None: the laws then skip the term, which
    changes no bit either (u − 0.0 = u).
    """
    bias = None if len(v) < 9 or (v[7] == 0.0 and v[8] == 0.0) else np.array([v[7], v[8]])
    return PlantParameters(
        np.array([[v[0], v[1]], [v[1], v[2]]]),
        np.array([[v[3], v[4]], [v[4], v[5]]]),
        float(v[6]),
        bias,
    )
