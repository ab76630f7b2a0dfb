"""The estimators' codes in the compiled loop: one list."""

from __future__ import annotations

from enum import IntEnum


class EstimatorCode(IntEnum):
    """Which estimator a compiled loop runs (``gyro_sim.loop.compiled.law_loop`` builds one loop per code)."""

    NONE = 0
    """No estimator: a law that is not adaptive (the dull law) runs on the nominal plant."""
    GRADIENT = 1
    """The paper's gradient laws, eq. (16) (``gyro_estimator.adaptive``)."""
    LEAST_SQUARES = 2
    """Least squares on the sampled-data model (``gyro_estimator.least_squares``)."""
    DEMODULATOR = 3
    """The rate of law ftr, demodulated (``gyro_estimator.demodulator``)."""
    KALMAN = 4
    """An extended Kalman filter of the state and θ on the measured position (``gyro_estimator.kalman``)."""
