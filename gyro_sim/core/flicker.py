"""The front end's flicker: a 1/f wander of y's group delay relative to x's, the rate's bias instability.

A front end's 1/f noise reaches the rate through its phase, not its amplitude: additive 1/f position
noise sits at baseband, far below the drive lines, where the estimators' force states absorb it, while a
slow wander δτ(t) of the x/y delay mismatch mixes the quadrature into the rate as a static mismatch does
(~4,400 °/h per ns for least squares, ../shared/physics/READOUT.md): bias(t) = S·δτ(t) for changes slower
than the estimator's memory, S the loop's sensitivity to a static ``readout.delay_mismatch``.

δτ is a sum of ``len(FLICKER_TIMES)`` first-order Gauss–Markov terms, time constants a factor √10 apart
from 10 ms to 10⁴ s, each of variance h₋₁·ln √10: their one-sided PSD is h₋₁/f (within 0.1 dB from
0.3 mHz to 1 Hz) and their Allan deviation the flicker floor σ_f = √(2 ln 2 · h₋₁) =
``readout.delay_flicker`` (within 1.3 % from 0.3 s to 1,000 s; ``flicker_adev`` gives it exactly). Each term
starts from its stationary distribution, is sampled every ``DRIFT_PERIODS`` control periods (1 ms on the
paper's grid) by its exact discretisation and held in between, as the temperature drift is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.compiled import kernel
from gyro_sim.core.draws import generator
from gyro_sim.core.drift import DRIFT_PERIODS

FLICKER_TIMES = 10.0 ** np.arange(-2.0, 4.01, 0.5)
"""The Gauss–Markov terms' time constants [s]: 10 ms … 10⁴ s, √10 apart (13 terms)."""
FLICKER_CHILD = 6
"""The child stream of ``disturbance.seed`` the flicker draws from (``gyro_sim.core.draws.generator``)."""


def term_variance(floor: float) -> float:
    """Each term's variance [s²] for the Allan floor ``floor`` [s]: h₋₁ ln r, h₋₁ = σ_f²/(2 ln 2), r = √10."""
    return float(floor**2 / (2.0 * np.log(2.0)) * np.log(np.sqrt(10.0)))


def flicker_adev(floor: float, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The exact Allan deviation [s] of the (continuous) sum of terms at averaging times ``tau`` [s].

    A Gauss–Markov term of variance s² and time constant T has σ²(τ) = (2s²T/τ)·[1 − T/(2τ)·(3 − 4e^{−τ/T}
    + e^{−2τ/T})]; the terms are independent, so their Allan variances add. The 1 ms hold adds ~(1 ms/τ)² of it.
    """
    tau = np.asarray(tau, dtype=np.float64)[..., None]
    x = tau / FLICKER_TIMES
    avar = 2.0 * term_variance(floor) * FLICKER_TIMES / tau * (1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x))
                                                                / (2.0 * x))
    return np.asarray(np.sqrt(avar.sum(axis=-1)))


class FlickerStream:
    """δτ [s] of each control period, in consecutive blocks: the same bits as one whole sequence.

    Args:
        floor: The Allan floor σ_f [s] (``readout.delay_flicker``, > 0).
        sample_time: The time between two samples [s] (``DRIFT_PERIODS`` control periods).
        seed: ``disturbance.seed`` (its child stream ``FLICKER_CHILD``).
    """

    def __init__(self, floor: float, sample_time: float, seed: int) -> None:
        self._rng = generator(seed, FLICKER_CHILD)
        self._decay = np.exp(-sample_time / FLICKER_TIMES)
        s = np.sqrt(term_variance(floor))
        self._kick = s * np.sqrt(1.0 - self._decay**2)
        self._terms = s * self._rng.standard_normal(len(FLICKER_TIMES))  # stationary start
        self._value = float(self._terms.sum())
        self._sample = 0
        self._next = 0

    def block_into(self, start: int, stop: int, out: NDArray[np.float64]) -> None:
        """Write δτ [s] of periods start … stop − 1 into ``out`` (a 1-D view; consecutive blocks)."""
        if start != self._next:
            raise ValueError(f"block {start}…{stop} is not the next block (from {self._next}) of the stream")
        last = (stop - 1) // DRIFT_PERIODS if stop > start else self._sample
        values = self.samples(last - self._sample)
        out[:] = values[np.arange(start, stop) // DRIFT_PERIODS - self._sample]
        self._sample, self._next = last, stop

    def samples(self, count: int) -> NDArray[np.float64]:
        """The held sample and the ``count`` next ones [s] (what ``block_into`` holds; the stream moves on)."""
        values = np.empty(count + 1)
        values[0] = self._value
        if count:
            kicks = self._rng.standard_normal((count, len(FLICKER_TIMES))) * self._kick
            gauss_markov_into(self._decay, kicks, self._terms, values[1:])
            self._value = float(values[-1])
        return values


@kernel
def gauss_markov_into(decay: NDArray[np.float64], kicks: NDArray[np.float64], terms: NDArray[np.float64],
                      out: NDArray[np.float64]) -> None:
    """Advance the terms by one sample per row of ``kicks`` (terms_m ← a_m terms_m + kick_m), their sum into ``out``."""
    for j in range(kicks.shape[0]):  # sequential: the recursion is the process
        total = 0.0
        for m in range(terms.shape[0]):
            terms[m] = decay[m] * terms[m] + kicks[j, m]
            total += terms[m]
        out[j] = total
