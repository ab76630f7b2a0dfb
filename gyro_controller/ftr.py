"""The industry's gyro loop: drive PLL + AGC on x, force-to-rebalance and quadrature nulling on y.

The drive axis x is held at its resonance by a phase-locked loop and at amplitude A by an automatic
gain control; the sense axis y is held at zero by two integrators in the drive's frame, the
rebalance (in phase with ẋ, where the Coriolis force 2Ω_z ẋ acts) and the quadrature (in phase
with x, where the coupling spring K_xy x acts) loops, over a stiffening and damping feedback that
keeps the sense mode fast and stable for any mode split. The rate is read by the demodulator
(``gyro_estimator.demodulator``) from the rebalance force u_y and the measured drive; nothing here is
given the true plant: the PLL starts at the nominal resonance √K0_xx and finds the true one.

All quantities are non-dimensional (time in 1/ω0, length in q0, force in m·q0·ω0²).
Per period, with the oscillator's phase ψ = atan2(x·ω̂, ẋ) and amplitude Â = √(x² + (ẋ/ω̂)²)
measured from the state (no demodulation filter: x and ẋ give both at once):

- PLL: e = wrap(ψ − φ); ω̂ ← ω̂ + ω_n² e h; φ ← φ + (ω̂ + 2ζω_n e) h (ζ = ``PLL_DAMPING``);
- AGC: u_x = a cos φ_m, a = 2ω̂ (2ω_a (A − Â) + ω_a² ∫(A − Â)) (the drive mode's envelope
  Ȧ ≈ a/(2ω) made a critically damped second-order loop of bandwidth ω_a);
- sense: u_y = r_I cos φ_m + r_Q sin φ_m − k_s y − k_d ẏ, with y's in-phase and quadrature parts
  y_I = y cos φ − (ẏ/ω̂) sin φ, y_Q = y sin φ + (ẏ/ω̂) cos φ driven to zero by
  r_I ← r_I − ω_r y_I h / G, r_Q ← r_Q − ω_q y_Q h / G, G = 1/(K0_yy + k_s − ω̂²) the stiffened
  sense axis' static gain at the drive frequency (nominal plant).

φ_m = φ + ω̂h/2: the force is held over the period (zero-order hold), which delays it by h/2;
modulating at the period's middle removes that delay (without it the quadrature force, 200× the
Coriolis force of 10 rad/s, leaks ω h/2 = 1 % of itself into the rate channel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import cos_sin, inline_kernel
from gyro_sim.core.model import PlantParameters
from gyro_sim.core.parameters import ParameterSpec

PLL_DAMPING = 0.7
"""ζ of the PLL's second-order loop."""
PHASE, FREQUENCY, AMPLITUDE_INTEGRAL, REBALANCE, QUADRATURE = range(5)
"""Where the loop keeps its state: φ [rad], ω̂ [units of ω0], ∫(A − Â) dt, r_I and r_Q [force]."""
STATE = 5
"""Entries of the loop's state."""
_AMPLITUDE, _PLL, _AGC, _REBALANCE_BW, _QUADRATURE_BW, _STIFFNESS, _DAMPING, _SENSE_K = range(8)
FtrState = tuple[float, float, float, float, float]
"""The loop's state as a kernel holds it (``STATE`` entries)."""
GAINS = 8
"""Entries of ``FtrGains.array``."""


@dataclass(frozen=True)
class FtrGains:
    """Set-point and loop bandwidths of the force-to-rebalance loop (non-dimensional).

    Attributes:
        amplitude: Drive amplitude A [units of q0].
        pll_bandwidth: Natural frequency ω_n of the PLL [units of ω0].
        agc_bandwidth: Bandwidth ω_a of the amplitude loop [units of ω0].
        rebalance_bandwidth: Bandwidth ω_r of the rebalance (in-phase) loop [units of ω0].
        quadrature_bandwidth: Bandwidth ω_q of the quadrature loop [units of ω0].
        sense_stiffness: k_s of the sense axis' position feedback.
        sense_damping: k_d of the sense axis' velocity feedback.
        nominal: The nominal plant (its K0_xx starts the PLL, its K0_yy gives G).
    """

    amplitude: float
    pll_bandwidth: float
    agc_bandwidth: float
    rebalance_bandwidth: float
    quadrature_bandwidth: float
    sense_stiffness: float
    sense_damping: float
    nominal: PlantParameters

    @property
    def array(self) -> NDArray[np.float64]:
        """The gains as ``ftr_step`` takes them."""
        return np.array([self.amplitude, self.pll_bandwidth, self.agc_bandwidth, self.rebalance_bandwidth,
                         self.quadrature_bandwidth, self.sense_stiffness, self.sense_damping,
                         float(self.nominal.stiffness[1, 1])])

    def initial_state(self) -> NDArray[np.float64]:
        """The loop at rest: φ = 0, ω̂ = √K0_xx (the nominal resonance), no force."""
        state = np.zeros(STATE)
        state[FREQUENCY] = math.sqrt(float(self.nominal.stiffness[0, 0]))
        return state


@inline_kernel
def ftr_step(x: tuple[float, float, float, float], state: FtrState, gains: NDArray[np.float64],
             h: float) -> tuple[float, float, FtrState]:
    """(u_x, u_y, state_{k+1}) from x_k and the loop's state (see the module's equations)."""
    phase, w, integral, r_i, r_q = state[PHASE], state[FREQUENCY], state[AMPLITUDE_INTEGRAL], state[REBALANCE], \
        state[QUADRATURE]
    error = math.atan2(x[0] * w, x[2]) - phase
    if not -math.pi <= error < math.pi:  # ψ and φ are in [−π, π]: one turn, but any for a wild period
        error = (error + math.pi) % math.tau - math.pi
    velocity = x[2] / w
    amplitude_error = gains[_AMPLITUDE] - math.sqrt(x[0] * x[0] + velocity * velocity)
    c, s = math.cos(phase), math.sin(phase)
    ch, sh = cos_sin(0.5 * w * h)
    cm, sm = c * ch - s * sh, s * ch + c * sh  # cos, sin of φ_m = φ + ω̂h/2
    agc = gains[_AGC]
    ux = 2.0 * w * (2.0 * agc * amplitude_error + agc * agc * integral) * cm
    uy = r_i * cm + r_q * sm - gains[_STIFFNESS] * x[1] - gains[_DAMPING] * x[3]
    sense_velocity = x[3] / w
    y_i = x[1] * c - sense_velocity * s
    y_q = x[1] * s + sense_velocity * c
    stiffness = max(abs(gains[_SENSE_K] + gains[_STIFFNESS] - w * w), 1.0)  # 1/G, kept away from 0
    pll = gains[_PLL]
    phase = phase + (w + 2.0 * PLL_DAMPING * pll * error) * h
    if phase >= math.pi:  # φ kept in [−π, π): cos and sin keep their precision over 10⁹ periods
        phase -= math.tau
    elif phase < -math.pi:
        phase += math.tau
    w = w + pll * pll * error * h
    integral = integral + amplitude_error * h
    r_i = r_i - gains[_REBALANCE_BW] * stiffness * y_i * h
    r_q = r_q - gains[_QUADRATURE_BW] * stiffness * y_q * h
    return ux, uy, (phase, w, integral, r_i, r_q)


FTR_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("ftr.amplitude", "controller", 1e-6,
                  "law ftr: drive amplitude A held by the AGC [m] (1e-6 = q0 of the paper's device)",
                  minimum=0.0, open_minimum=True),
    *(ParameterSpec(f"ftr.{loop}_bandwidth", "controller", 2.0,
                    f"law ftr: {what} (units of omega0; 2.0 = 2,000 rad/s)", minimum=0.0, open_minimum=True)
      for loop, what in (("pll", "natural frequency of the drive PLL (damping 0.7); it starts at the nominal "
                                 "resonance sqrt(K0_xx) and locks to the true one"),
                         ("agc", "bandwidth of the amplitude loop, critically damped"),
                         ("rebalance", "bandwidth of the rebalance loop that nulls y in phase with dx/dt"),
                         ("quadrature", "bandwidth of the quadrature loop that nulls y in phase with x"))),
    ParameterSpec("ftr.sense_stiffness", "controller", 1000.0,
                  "law ftr: position feedback k_s on y (non-dimensional stiffness, as K): keeps the sense "
                  "mode above the drive for any mode split", minimum=0.0),
    ParameterSpec("ftr.sense_damping", "controller", 10.0,
                  "law ftr: velocity feedback k_d on y (non-dimensional damping, as D): damps the sense mode's "
                  "ringing", minimum=0.0),
)
"""The parameters of law ftr (group ``controller``)."""
