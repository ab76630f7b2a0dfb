"""Signal fits shared by the metrics and the datasheet: the response of a rate channel to a sine."""

from __future__ import annotations

import numpy as np

from gyro_sim.core.model import Vector


def sine_response(t: Vector, rate_in: Vector, rate_out: Vector, frequency_hz: float) -> tuple[float, float]:
    """Amplitude ratio and phase [deg] of ``rate_out`` against ``rate_in`` at ``frequency_hz``.

    Both are fitted with c + a sin(ωt) + b cos(ωt) by least squares (``t`` in seconds; whole
    periods give the cleanest fit); the phase is negative for a lag.
    """
    w = 2.0 * np.pi * frequency_hz
    basis = np.vstack([np.ones_like(t), np.sin(w * t), np.cos(w * t)]).T

    def phasor(y: Vector) -> complex:
        _, a, b = np.linalg.lstsq(basis, y, rcond=None)[0]
        return complex(a, b)  # a sin + b cos = Im[(a + ib) e^{iωt}]

    h = phasor(rate_out) / phasor(rate_in)
    return float(abs(h)), float(np.degrees(np.angle(h)))
