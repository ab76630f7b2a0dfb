"""The gyro's published rate for an estimator whose output 'imu' averages (the gradient law)."""

from __future__ import annotations

from gyro_sim.core.model import NO_STDDEV


class RateAverager:
    """The mean of the rate output o_k over each ``periods`` consecutive steps (a boxcar).

    The sum runs in step order from 0.0 and is divided once, as the compiled loop's means are,
    so the node's 'imu', a simulated bag's and ``gyro_simulate --rate-out`` agree bit for bit.

    Args:
        periods: Steps per mean (``LoopConfig.imu_periods``, ≥ 1).
    """

    def __init__(self, periods: int) -> None:
        self._periods = periods
        self._sum = 0.0
        self._count = 0

    def add(self, rate: float) -> float | None:
        """Take o_k; return the interval's mean when this step completes one, else None."""
        self._sum += rate
        self._count += 1
        if self._count < self._periods:
            return None
        mean = self._sum / self._periods
        self._sum, self._count = 0.0, 0
        return mean


def published_variance(stddev: float, omega0: float, stated: float) -> float:
    """The variance [(rad/s)²] 'imu' carries: the output's 1σ² in rad/s, or ``stated`` without one."""
    return stated if stddev == NO_STDDEV else (stddev * omega0) ** 2
