"""The true angular rate Ω_z(t) of the frame: constant, step, ramp, sine or chirp.

Parameters come in physical units (rad/s, rad/s², Hz of physical time) and are converted
once here; the loop works in ω0 units (Ω ← Ω/ω0, t ← ω0 t, so f [Hz] → 2π f/ω0 rad per
time unit). Like the disturbance, the rate is sampled at t_k and held over the period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.lookahead import Lookahead
from gyro_sim.core.model import Vector

PROFILES = ("constant", "step", "ramp", "sine", "chirp", "topic")


@dataclass(frozen=True)
class RateProfile:
    """Ω_z(t) = offset + the profile's part (all non-dimensional, units of ω0 and 1/ω0).

    Attributes:
        kind: One of ``PROFILES``.
        offset: Ω_z before a step, the ramp's start, the sine's mean (``physical.omega_z``).
        amplitude: The step's height, or the sine's / chirp's amplitude.
        start: When the step happens or the ramp starts (time).
        slope: The ramp's dΩ_z/dt.
        frequency: The sine's angular frequency (rad per time unit).
        phase: The sine's phase [rad].
        sweep: (start, end) angular frequency of the chirp, swept linearly over ``duration``.
        duration: The run's length (time), for the chirp.
        samples: For ``topic``: (first period, rate) of the input samples received, in order. A
            sample stamped s acts from the first period k with t_k >= s (``first_period``); Ω_z(t_k)
            is the latest sample at or before t_k (zero-order hold), ``offset`` before the first.
        dt: Control period, to put a time on the grid for ``topic``.
    """

    kind: str = "constant"
    offset: float = 0.0
    amplitude: float = 0.0
    start: float = 0.0
    slope: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    sweep: tuple[float, float] = (0.0, 0.0)
    duration: float = 1.0
    samples: tuple[NDArray[np.int64], Vector] | None = None
    dt: float = 1.0

    @classmethod
    def physical(cls, kind: str, omega0: float, offset_rad_s: float, amplitude_rad_s: float, start: float,
                 slope_rad_s2: float, frequency_hz: float, phase: float, sweep_hz: tuple[float, float],
                 duration: float, dt: float = 1.0) -> RateProfile:
        """Convert from rad/s, rad/s² and Hz of physical time (times stay in units of 1/ω0)."""
        def angular(f: float) -> float:
            return 2.0 * np.pi * f / omega0

        return cls(kind, offset_rad_s / omega0, amplitude_rad_s / omega0, start, slope_rad_s2 / omega0**2,
                   angular(frequency_hz), phase, (angular(sweep_hz[0]), angular(sweep_hz[1])), duration, None, dt)

    def at(self, t: Vector) -> Vector:
        """Ω_z at the times ``t`` (non-dimensional)."""
        base = np.full(np.shape(t), self.offset)
        if self.kind == "step":
            return base + np.where(t >= self.start, self.amplitude, 0.0)
        if self.kind == "ramp":
            return base + self.slope * np.maximum(t - self.start, 0.0)
        if self.kind == "sine":
            return base + self.amplitude * np.sin(self.frequency * t + self.phase)
        if self.kind == "topic":
            return self.at_periods(np.rint(np.asarray(t) / self.dt).astype(np.int64))
        if self.kind == "chirp":  # instantaneous frequency w0 + (w1 − w0) t / T
            w0, w1 = self.sweep
            return base + self.amplitude * np.sin(w0 * t + 0.5 * (w1 - w0) * t * t / self.duration)
        return base


    def at_periods(self, k: NDArray[np.int64]) -> Vector:
        """Ω_z in the periods ``k``; exact on the grid (``topic`` compares period indices, not times)."""
        if self.kind != "topic":
            return self.at(k.astype(np.float64) * self.dt)
        if self.samples is None or len(self.samples[0]) == 0:
            return np.full(np.shape(k), self.offset)
        first, rates = self.samples
        i = np.searchsorted(first, k, side="right") - 1
        held: Vector = np.where(i >= 0, rates[np.maximum(i, 0)], self.offset)
        return held


def first_period(stamp_ns: int, dt_ns: int) -> int:
    """The first period k whose t_k = k·dt is at or after the stamp: where a sample starts to act."""
    return max(-(-stamp_ns // dt_ns), 0)


def rate_sequence(profile: RateProfile, steps: int, dt: float) -> Vector:
    """Ω_z at t_k = k·dt for k = 0 … steps − 1, each held over its period."""
    if profile.kind == "topic":
        return profile.at_periods(np.arange(steps, dtype=np.int64))
    return profile.at(np.arange(steps, dtype=np.float64) * dt)


class RateTable(Lookahead):
    """Ω_z(t_k) one period at a time, evaluated ``BLOCK`` periods ahead (memory O(BLOCK), same bits).

    Args:
        profile: The rate profile.
    """

    def __init__(self, profile: RateProfile) -> None:
        def fill(start: int, stop: int, out: NDArray[np.float64]) -> None:
            out[:] = profile.at_periods(np.arange(start, stop, dtype=np.int64))

        super().__init__(fill)

    def at_step(self, k: int) -> float:
        """Ω_z of period k."""
        return float(self._row(k))
