"""The estimator families behind one interface; ``ESTIMATORS`` is the only list of their names.

Every estimator is advanced once per step with x_k, e2_k and u_{k−1} and then gives
θ̂_{k+1} (``estimate``) and its 1σ (``stddev``, None if it has none), so the pure loop
and the estimator node call the same two lines.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from gyro_estimator.adaptive import AdaptationGains, update_estimates
from gyro_estimator.least_squares import LeastSquaresEstimator, LeastSquaresSettings
from gyro_sim.core.model import PlantParameters, Vector


class Estimator(Protocol):
    """What the loop needs of an estimator."""

    needs_control: bool
    """True if ``update`` uses u_{k−1} (the node then subscribes to ``control``)."""

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """Take in step k: x_k = (q, q̇), the error signal e2_k and u_{k−1} (None at k = 0)."""

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update."""

    def stddev(self) -> Vector | None:
        """1σ of each entry of ``to_vector(estimate())``, or None."""

    def retune(self, gains: AdaptationGains) -> None:
        """Take run-time changes of the adaptation gains."""


class GradientEstimator:
    """The paper's gradient laws, eq. (16) (explicit Euler): no uncertainty, no use of u.

    Args:
        initial: θ̂_0.
        gains: γ_D, γ_K, γ_Ω.
        dt: Control period h.
    """

    needs_control = False

    def __init__(self, initial: PlantParameters, gains: AdaptationGains, dt: float) -> None:
        self._model = initial
        self._gains = gains
        self._dt = dt

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """θ̂_{k+1} = θ̂_k + h θ̂̇(x_k, e2_k)."""
        self._model = update_estimates(self._model, q, dq, e2, self._gains, self._dt)

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update."""
        return self._model

    def stddev(self) -> Vector | None:
        """None: the gradient law gives no uncertainty."""
        return None

    def retune(self, gains: AdaptationGains) -> None:
        """New γ from the next update on."""
        self._gains = gains


class LeastSquares:
    """``LeastSquaresEstimator`` behind the common interface (it uses u_{k−1}, not e2).

    Args:
        initial: θ̂_0.
        settings: Prior, forgetting, jump test.
        dt: Control period h.
    """

    needs_control = True

    def __init__(self, initial: PlantParameters, settings: LeastSquaresSettings, dt: float) -> None:
        self.core = LeastSquaresEstimator(initial, dt, settings)

    def update(self, q: Vector, dq: Vector, e2: Vector, u_prev: Vector | None) -> None:
        """Add the equations of period k − 1 (from x_{k−1}, x_k, u_{k−1})."""
        self.core.update(q, dq, u_prev)

    def estimate(self) -> PlantParameters:
        """θ̂ after the last update, d̄ included."""
        return self.core.estimate()

    def stddev(self) -> Vector | None:
        """1σ of each entry of θ̂."""
        return self.core.stddev()

    def retune(self, gains: AdaptationGains) -> None:
        """Nothing to do: the γ are the gradient law's."""


EstimatorFactory = Callable[[PlantParameters, AdaptationGains, LeastSquaresSettings, float], Estimator]

ESTIMATORS: dict[str, EstimatorFactory] = {
    "gradient": lambda initial, gains, _settings, dt: GradientEstimator(initial, gains, dt),
    "least_squares": lambda initial, _gains, settings, dt: LeastSquares(initial, settings, dt),
}
"""``estimator.method`` → a factory (θ̂_0, γ, least-squares settings, h) → estimator."""
