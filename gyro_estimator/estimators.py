"""The estimator families behind one interface; ``ESTIMATORS`` is the only list of their names.

Every estimator is advanced once per step with x_k, e2_k and u_{k−1} and then gives
θ̂_{k+1} (``estimate``) and its 1σ (``stddev``, None if it has none), so the pure loop
and the estimator node call the same two lines.
"""

from __future__ import annotations

from typing import ClassVar, Protocol

import numpy as np

from gyro_estimator.adaptive import gradient_step
from gyro_estimator.codes import EstimatorCode
from gyro_estimator.demodulator import DemodulatorEstimator
from gyro_estimator.kalman import KalmanEstimator
from gyro_estimator.least_squares import LeastSquaresEstimator, LeastSquaresSettings
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.model import NO_STDDEV, OMEGA_INDEX, PlantParameters, Vector, from_vector, to_vector


class Estimator(Protocol):
    """What the loop needs of an estimator."""

    needs_control: ClassVar[bool]
    """True if ``update`` uses u_{k−1} (the node then subscribes to ``control``)."""
    code: ClassVar[int]
    """The estimator's code in the compiled loop."""
    sampled_output: ClassVar[bool]
    """True if the rate output is band-limited and 'imu' samples it; False: 'imu' averages it."""
    @property
    def theta(self) -> Vector:
        """θ̂ after the last update: the 9 entries of ``ESTIMATE_NAMES``."""

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> Estimator:
        """An estimator at θ̂_0 = ``initial`` with the settings it uses of the others."""

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """Take in step k: x_k = (q, q̇), the error signal e2_k and u_{k−1} (None at k = 0)."""

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update."""

    def stddev(self) -> Vector | None:
        """1σ of each entry of ``to_vector(estimate())``, or None."""

    def output(self) -> tuple[float, float]:
        """The gyro's rate output after the last update and its 1σ (``NO_STDDEV`` if none), non-dimensional."""

    def retune(self, gains: AdaptationGains) -> None:
        """Take run-time changes of the adaptation gains."""


class GradientEstimator:
    """The paper's gradient laws, eq. (16) (explicit Euler): no uncertainty, no use of u.

    Args:
        initial: θ̂_0.
        gains: γ_D, γ_K, γ_Ω.
        dt: Control period h.
    """

    needs_control: ClassVar[bool] = False
    code: ClassVar[int] = EstimatorCode.GRADIENT
    sampled_output: ClassVar[bool] = False  # Ω̂_z carries the drive's ripple: 'imu' averages it

    def __init__(self, initial: PlantParameters, gains: AdaptationGains, dt: float) -> None:
        self.theta = np.array(to_vector(initial))
        """θ̂ (9,)."""
        self._gamma = gains.array
        self._dt = dt

    @classmethod
    def create(cls, initial: PlantParameters, gains: AdaptationGains, settings: LeastSquaresSettings,
               dt: float) -> GradientEstimator:
        """The gradient law at θ̂_0 = ``initial`` with gains γ (the least-squares settings are not its)."""
        return cls(initial, gains, dt)

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """θ̂_{k+1} = θ̂_k + h θ̂̇(x_k, e2_k) (``gradient_step``)."""
        gradient_step(self.theta, np.concatenate([q, dq]), float(e2[0]), float(e2[1]), self._gamma, self._dt,
                      self.theta)

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update."""
        return from_vector(self.theta)

    def output(self) -> tuple[float, float]:
        """Ω̂_z itself (the gradient law is a low-pass of its own), without a 1σ."""
        return float(self.theta[OMEGA_INDEX]), NO_STDDEV

    def stddev(self) -> Vector | None:
        """None: the gradient law gives no uncertainty."""
        return None

    def retune(self, gains: AdaptationGains) -> None:
        """New γ from the next update on."""
        self._gamma = gains.array


ESTIMATORS: dict[str, type[Estimator]] = {"gradient": GradientEstimator, "least_squares": LeastSquaresEstimator,
                                          "demodulator": DemodulatorEstimator, "kalman": KalmanEstimator}
"""``estimator.method`` → the estimator class (``create`` builds one)."""
