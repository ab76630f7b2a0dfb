"""The pick-off: what a displacement readout's white noise costs the angular-rate estimate.

A real gyro measures the proof mass's position through a capacitive pick-off and its amplifier, never
its velocity. White readout noise of one-sided amplitude spectral density q_n [m/√Hz] per axis (x and y,
independent) then adds to the thermal force noise: seen as a force, a position error n costs Z(ω)·n,
with the full 2×2 dynamic stiffness Z(ω) = K − ω² + iω(D + 2Ω_z J) (force per mass, the model's units).
For drive lines of position phasor Q at ω (q = Re Q e^{iωt}) the Fisher information rate on Ω_z is

    I = ½ Σ_lines Fᴴ (S + (r/2)·Z Zᴴ)⁻¹ F,   F = 2iω·J Q,   J = [[0, −1], [1, 0]],

with S the two-sided thermal force PSD (``gyro_sim.core.thermal.force_psd``) and r/2 the two-sided
readout PSD (r = q_n² in the model's units), and the ARW limit is N = 1/√I. Both channels see the
readout noise through the same Z: one scalar per axis would miss the coupling (up to 2.5× for FTR).
It is the Whittle form of the Fisher information of a stationary linear-Gaussian model; a
Kalman–Bucy filter's innovations give the same (test/test_readout.py; ../shared/physics/READOUT.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import State, inline_kernel, kernel
from gyro_sim.core.draws import NormalStream
from gyro_sim.core.model import Matrix, PhysicalParameters, PlantParameters
from gyro_sim.core.plant import true_acceleration

READOUT_LEVELS = (0.0, 1e-15, 1e-14, 1e-13)
"""Pick-off noise levels [m/√Hz] the tools state limits at: none, an ideal amplifier, a good charge
amplifier (1.7e-14 is published), a transimpedance front end (1.3e-13); MEMS readout chips: 1e-13–1e-12."""

_J = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass(frozen=True)
class PickOff:
    """The position readout of one run: white noise, then an ADC.

    Attributes:
        position_noise: q_n, one-sided ASD per axis [m/√Hz] (0: none).
        bits: The ADC's resolution (0: no ADC).
        full_scale: The ADC's range ±full_scale [m].
        seed: Seed of the draws (the child stream 3 of ``disturbance.seed``).
        delay: The front end's group delay on x [s] (known to the filter).
        delay_mismatch: y's delay minus x's [s] (not known to the filter).
        delay_flicker: The Allan floor [s] of the mismatch's 1/f wander (``gyro_sim.core.flicker``; 0: none).
        delay_error: The filter's error in ``delay`` [s]: it undoes delay + delay_error (0: calibrated).
    """

    position_noise: float
    bits: int
    full_scale: float
    seed: int
    delay: float = 0.0
    delay_mismatch: float = 0.0
    delay_flicker: float = 0.0
    delay_error: float = 0.0

    def sigma(self, physical: PhysicalParameters, dt: float) -> float:
        """The noise's std a sample [q0] at the control period dt (one sample a period): √(r/(2h))."""
        return float(np.sqrt(readout_psd(self.position_noise, physical) / (2.0 * dt)))

    def lsb(self, physical: PhysicalParameters) -> float:
        """One LSB [q0] (0 without an ADC)."""
        return quantiser(self.bits, self.full_scale)[0] / physical.q0

    def variance(self, physical: PhysicalParameters, dt: float) -> float:
        """What a sample's error has, noise and rounding [q0²]: σ² + Δ²/12."""
        return self.sigma(physical, dt) ** 2 + self.lsb(physical) ** 2 / 12.0

    def asd(self, physical: PhysicalParameters, dt: float) -> float:
        """The white ASD [m/√Hz] of noise and rounding together, at one sample a period dt."""
        rate = physical.omega0 / dt
        adc = quantisation_asd(self.bits, self.full_scale, rate) if self.bits > 0 else 0.0
        return float(np.hypot(self.position_noise, adc))


class ReadoutStream(NormalStream):
    """The pick-off's standard normals, 2 a period (child stream 3 of the seed), in consecutive blocks.

    Args:
        seed: ``PickOff.seed``.
    """

    def __init__(self, seed: int) -> None:
        super().__init__(seed, 3)


def quantiser(bits: int, full_scale: float) -> tuple[float, float]:
    """(LSB, 2^(bits−1)) of a two's-complement converter of ``bits`` over ±``full_scale`` ((0, 0): none).

    The LSB in the units of ``full_scale``; 2^(bits−1) codes on each side of zero (``quantised``).
    """
    if bits <= 0:
        return 0.0, 0.0
    return 2.0 * full_scale / 2.0**bits, 2.0 ** (bits - 1)


@kernel
def quantised(y: float, lsb: float, half_codes: float) -> tuple[float, bool]:
    """Y rounded to the nearest of the 2·half_codes codes of width ``lsb`` (two's complement), and clipped?

    The ADC of the pick-off and the DAC of the actuator alike.
    """
    code = np.floor(y / lsb + 0.5)
    if code > half_codes - 1.0:
        return (half_codes - 1.0) * lsb, True
    if code < -half_codes:
        return -half_codes * lsb, True
    return code * lsb, False


@inline_kernel
def measured_position(x: State, noise_x: float, noise_y: float, sigma: float, delay_x: float, delay_y: float,
                      lsb: float, half_codes: float, damping: NDArray[np.float64], stiffness: NDArray[np.float64],
                      omega_z: float, u_prev: tuple[float, float]) -> tuple[float, float, bool]:
    """The pick-off's sample y_k of x_k: (y_x, y_y) [q0] and whether the ADC clipped either axis.

    White noise of std ``sigma`` a sample (``noise_x``, ``noise_y``: its standard normals), each axis read
    ``delay_x``, ``delay_y`` [1/ω0] late: q(t_k − τ) = q_k − τ q̇_k + τ²/2 q̈_k⁻, q̈ of the true plant
    (``damping``, ``stiffness``, Ω_z of the last period) under u_{k−1}; the next term is ~(ωτ)³/6 of q. Then
    the ADC (``lsb`` > 0: ``quantised``). The plant node and the compiled loop call it alike.
    """
    y0, y1 = x[0] + sigma * noise_x, x[1] + sigma * noise_y
    if delay_y != 0.0 or delay_x != 0.0:
        ax, ay = true_acceleration(damping, stiffness, omega_z, x, u_prev)
        y0 += -delay_x * x[2] + 0.5 * delay_x * delay_x * ax
        y1 += -delay_y * x[3] + 0.5 * delay_y * delay_y * ay
    clipped = False
    if lsb > 0.0:
        y0, clip0 = quantised(y0, lsb, half_codes)
        y1, clip1 = quantised(y1, lsb, half_codes)
        clipped = clip0 or clip1
    return y0, y1, clipped


def quantisation_asd(bits: int, full_scale: float, sample_rate: float) -> float:
    """The white-noise ASD [m/√Hz] of an ADC of ``bits`` over ±``full_scale`` [m] at ``sample_rate`` [Hz].

    One LSB Δ = 2·full_scale/2^bits; rounding adds Δ²/12 a sample, spread over 0 … sample_rate/2:
    q = Δ/√(6·sample_rate) (16 bits over ±2 µm at 1 MS/s: 2.5e-14 m/√Hz; 20 bits 1.6e-15). It adds to the
    pick-off's in quadrature while the signal spans many LSBs (no clipping).
    """
    lsb, _ = quantiser(bits, full_scale)
    return float(lsb / np.sqrt(6.0 * sample_rate))


def readout_psd(position_noise: float, physical: PhysicalParameters) -> float:
    """The one-sided PSD r of a pick-off of ASD ``position_noise`` [m/√Hz], in the model's units.

    Length is counted in q0 and time in 1/ω0, so r = q_n²·ω0/q0².
    """
    return float(position_noise**2 * physical.omega0 / physical.q0**2)


def dynamic_stiffness(plant: PlantParameters, omega: float) -> NDArray[np.complex128]:
    """Z(ω) = K − ω² I + iω(D + 2Ω_z J), the force per mass [q0·ω0²] a position phasor [q0] at ω needs."""
    damping = np.asarray(plant.damping, dtype=float) + 2.0 * float(plant.omega_z) * _J
    return np.asarray(plant.stiffness, dtype=float) - omega**2 * np.eye(2) + 1j * omega * damping


def drive_lines(amplitude: NDArray[np.float64], frequency: NDArray[np.float64],
                phase: NDArray[np.float64]) -> list[tuple[float, NDArray[np.complex128]]]:
    """The drive q = A cos(ωt + φ) per axis as lines (ω, Q): axes at one frequency share a line."""
    lines: dict[float, NDArray[np.complex128]] = {}
    for axis in range(2):
        if amplitude[axis] == 0.0:
            continue
        q = lines.setdefault(float(frequency[axis]), np.zeros(2, dtype=complex))
        q[axis] += amplitude[axis] * np.exp(1j * phase[axis])
    return sorted(lines.items())


def fisher_rate(lines: Sequence[tuple[float, NDArray[np.complex128]]], psd: Matrix, plant: PlantParameters,
                readout: float) -> float:
    """I on Ω_z per unit of time, both in the model's units (module docstring).

    Args:
        lines: (ω, Q) of the drive (``drive_lines``).
        psd: Two-sided thermal force PSD per mass S (2×2, the model's units).
        plant: The true plant (Z's D, K, Ω_z).
        readout: One-sided readout PSD r per axis (``readout_psd``).
    """
    total = 0.0
    for omega, q in lines:
        z = dynamic_stiffness(plant, omega)
        noise = np.asarray(psd, dtype=complex) + readout / 2.0 * (z @ z.conj().T)
        force = 2j * omega * (_J @ q)
        total += 0.5 * float(np.real(force.conj() @ np.linalg.solve(noise, force)))
    return total


def arw_limit_with_readout(amplitude: NDArray[np.float64], frequency: NDArray[np.float64], phase: NDArray[np.float64],
                           psd: Matrix, plant: PlantParameters, physical: PhysicalParameters,
                           position_noise: float) -> float:
    """The ARW limit N [rad/√s] of a drive q = A cos(ωt + φ) under thermal and pick-off noise.

    Args:
        amplitude: [A1, A2] (units of q0).
        frequency: [ω1, ω2] (units of ω0).
        phase: [φ1, φ2] [rad].
        psd: Two-sided thermal force PSD per mass (``force_psd``; 2×2, the model's units).
        plant: The true plant.
        physical: ω0, q0 of the units.
        position_noise: q_n, the pick-off's one-sided ASD per axis [m/√Hz].

    Returns:
        N in rad/√s of physical time (inf if the drive carries no information).
    """
    rate = fisher_rate(drive_lines(amplitude, frequency, phase), psd, plant, readout_psd(position_noise, physical))
    # σ of Ω_z·ω0 over τ·ω0 units: N = ω0/√(I·ω0)
    return float(np.sqrt(physical.omega0 / rate)) if rate > 0.0 else float("inf")
