"""estimator_node: on each state x_k, advances θ_k → θ_{k+1} and publishes θ_{k+1} at once.

Subscribes to ``state`` (and to ``control`` for an estimator that uses u); publishes
``estimates``: position = θ_k = (D̂, K̂, Ω̂, d̂), velocity = their 1σ, stamped t_k.
θ_{k+1} depends only on x_k, θ_k (and u_{k−1}), so it is sent one step ahead: the
controller has it before x_{k+1} arrives, and the estimator is off the critical
path of the lockstep (plant → controller → plant). θ_0 goes out with x_0.

Behind a pick-off (``estimator.method: kalman``) it reads ``measured_position`` instead: on y_k (and u_{k−1})
the filter moves over period k − 1 and takes in y_k, then publishes θ̂_k and ``observed_state`` (q̂_k, q̇̂_k)
stamped t_k, which the controller reads: the filter is on the lockstep's path (plant → estimator → controller).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import Imu, JointState

from gyro_estimator.estimators import ESTIMATORS, Estimator
from gyro_estimator.kalman import KalmanEstimator
from gyro_estimator.rate_output import RateAverager, published_variance
from gyro_sim.core.error_signals import ERRORS, error_signals_at
from gyro_sim.core.model import ESTIMATE_NAMES, NO_STDDEV, OMEGA_INDEX, Vector
from gyro_sim.core.parameters import ParameterError, as_float, as_str
from gyro_sim.core.safety import estimates_diverged
from gyro_sim.loop import warmup
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.kalman import kalman_filter
from gyro_sim.ros.cdr import ImuCodec
from gyro_sim.ros.loop_node import LoopNode, Rejected
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import main_for, raw_publisher
from gyro_sim.ros.topics import CONTROL, ESTIMATES, IMU, MEASURED, OBSERVED, PARAMETERS, STATE
from gyro_sim.ros.watchdog import WatchedTopic

NO_UNCERTAINTY = [NO_STDDEV] * len(ESTIMATE_NAMES)


class EstimatorNode(LoopNode):
    """The estimator named by ``estimator.method``: eq. (16) driven by e2, or least squares on (x, u)."""

    group = "estimator"
    node_name = "estimator_node"

    def __init__(self, **kwargs: Any) -> None:
        """Create the node with θ_0 from ``initial_estimate.*``."""
        super().__init__(**kwargs)
        self._observed = self.cfg.estimator_method == "kalman"
        """The Kalman filter: it reads y_k and publishes θ̂_k and q̂_k after it (not θ_{k+1} ahead)."""
        if self._observed != (self.cfg.readout is not None):
            raise ParameterError(f"parameter 'estimator.method' = '{self.cfg.estimator_method}' with "
                                 f"{'no ' if self.cfg.readout is None else ''}pick-off (readout.position_noise, "
                                 "readout.bits): behind a pick-off the estimator is the Kalman filter 'kalman', which "
                                 "needs one")
        # The filter models the device (its temperature, drift, disturbance) and the loop (its law): built from the
        # plant's and the controller's run_parameters, which come before its first sample.
        self._estimator: Estimator | None = None if self._observed else self.cfg.make_estimator()
        self._peers: dict[str, dict[str, dict[str, Any]]] = {}  # run → group → its run_parameters
        self._k = 0
        self._states: dict[int, tuple[float, ...]] = {}
        self._controls: dict[int, Vector] = {}
        self._errors = np.empty(ERRORS)
        if not self._observed:
            warmup.estimator(self.cfg)  # load the compiled laws before the first step
        self._estimates_pub = self.create_publisher(JointState, ESTIMATES, LOOP_QOS)
        self._publish_raw = raw_publisher(self._estimates_pub)
        self._imu_codec = ImuCodec(as_str(self.values["imu.frame_id"]))
        self._imu_variance = as_float(self.values["imu.rate_variance"])
        self._imu_every = self.cfg.imu_periods
        sampled = ESTIMATORS[self.cfg.estimator_method].sampled_output
        self._averager = RateAverager(self._imu_every) if self._imu_every and not sampled else None
        self._publish_imu = raw_publisher(self.create_publisher(Imu, IMU, LOOP_QOS)) if self._imu_every else None
        self._input = MEASURED if self._observed else STATE
        if self._observed:
            self._publish_observed = raw_publisher(self.create_publisher(JointState, OBSERVED, LOOP_QOS))
        self.loop_subscription(JointState, self._input, self._on_state)
        if ESTIMATORS[self.cfg.estimator_method].needs_control:
            self.loop_subscription(WrenchStamped, CONTROL, self._on_control)
        self.watchdog.progressed("'{}' from the plant", self._input)

    def watched(self) -> tuple[WatchedTopic, ...]:
        """The plant's ``state`` or ``measured_position`` (and the controller's ``control`` if it uses u)."""
        state = WatchedTopic(self._input, JointState, "the plant", True)
        if not ESTIMATORS[self.cfg.estimator_method].needs_control:
            return (state,)
        return (state, WatchedTopic(CONTROL, WrenchStamped, "the controller", True))

    @property
    def progress_step(self) -> int:
        """The step whose state is due."""
        return self._k

    def diagnostic_values(self) -> dict[str, str]:
        """Step, Ω̂ and its 1σ [rad/s] (1σ 'n/a' for the gradient law)."""
        values = super().diagnostic_values()
        omega0 = self.cfg.physical.omega0
        if self._estimator is None:
            return values
        values["omega_estimate_rad_s"] = f"{float(self._estimator.estimate().omega_z) * omega0:.6g}"
        sd = self._estimator.stddev()
        values["omega_stddev_rad_s"] = "n/a" if sd is None else f"{float(sd[OMEGA_INDEX]) * omega0:.3g}"
        return values

    def describe(self) -> str:
        """The estimator method."""
        return f"estimator {self.cfg.estimator_method}"

    @property
    def started(self) -> bool:  # type: ignore[override]
        """True from the first state taken in on: before it, ``lockstep.startup_timeout`` applies."""
        return self._k > 0

    def _on_state(self, raw: bytes) -> None:
        if self.finished.done():
            return
        try:
            codec = self.codecs.measured if self._observed else self.codecs.state  # the run's, once it is known
            k, values = self.decode_step(codec, raw, self._k, self._k)
        except Rejected as r:
            self.reject(self._input, r.kind, r.detail)
            return
        self._states[k] = values
        self._step()

    def _on_control(self, raw: bytes) -> None:
        if self.finished.done():
            return
        try:  # u_{k-1} is needed with x_k; u_k may already come while x_k is processed
            k, values = self.decode_step(self.codecs.control, raw, self._k - 1, self._k)
        except Rejected as r:
            self.reject(CONTROL, r.kind, r.detail)
            return
        self._controls[k] = np.array(values[:2])
        self._step()

    def peer_parameters(self, group: str, run: str, parameters: dict[str, Any]) -> None:
        """Behind a pick-off: keep the plant's and the controller's documents, of which the filter is built."""
        if self._observed and group in ("plant", "controller"):
            self._peers.setdefault(run, {})[group] = parameters
            self._step()

    def _built_filter(self) -> bool:
        """Build the Kalman filter once this run's plant and controller documents are in: its device and loop.

        The filter models the plant's device (its temperature, drift, disturbance, front end) and its loop (law ftr
        holds D_xy, and its drive sets the memory's walk).
        """
        docs = self._peers.get(self.run_id or "", {}) if self.run_id is not None else {}
        if "plant" not in docs or "controller" not in docs:
            return False
        device = LoopConfig.from_values({**self.values, **docs["controller"], **docs["plant"]}, whole=False)
        self._estimator = kalman_filter(device)
        warmup.estimator(device)  # load the compiled filter before its first sample
        return True

    def _step(self) -> None:
        k = self._k
        if k not in self._states:
            return
        if self._estimator is None and not self._built_filter():
            self.watchdog.progressed("the plant's and the controller's '{}' (what the Kalman filter models)",
                                     PARAMETERS)
            return
        assert self._estimator is not None
        needs_u = self._estimator.needs_control and k > 0
        if needs_u and k - 1 not in self._controls:
            self.watchdog.progressed("'{}' of step {} from the controller", CONTROL, k - 1)
            return
        values = self._states.pop(k)
        u_prev = self._controls.pop(k - 1) if needs_u else None
        cfg = self.cfg
        if self.apply_pending(k):
            cfg = self.cfg
            self._estimator.retune(cfg.adaptation_gains)
        if k == 0 and not self._observed:
            self._publish(0, self._estimator.theta.tolist(), self._estimator.stddev())
        x = np.array(values)
        if self._observed:  # y_k: the filter reads no error signal
            self._estimator.update(x, x, x, u_prev)
        else:
            ref = cfg.reference
            error_signals_at(k, cfg.dt, x, ref.amplitude, ref.frequency, ref.phase, cfg.control_gains.c1,
                             self._errors)
            self._estimator.update(x[:2], x[2:], self._errors[4:6], u_prev)
        theta = self._estimator.theta.tolist()
        bound = as_float(self.values["safety.max_estimate"])
        if not all(abs(v) <= bound for v in theta) and (k > 0 or not self._observed):  # also NaN and inf
            self.fail(estimates_diverged(k if self._observed else k + 1, theta, bound))
            return
        sd = self._estimator.stddev()
        if self._observed:  # θ̂_k and q̂_k after y_k, for the controller's step k
            assert isinstance(self._estimator, KalmanEstimator)
            self._publish(k, theta, sd)
            self._publish_observed(self.codecs.state.encode(k * cfg.dt_ns, self._estimator.observed.tolist()))
        if self._publish_imu is not None:
            self._imu(k)
        self._k = k + 1
        if self._k == cfg.steps:
            self.finish()
        else:
            if not self._observed:
                self._publish(self._k, theta, sd)
            self.watchdog.progressed("'{}' of step {} from the plant", self._input, self._k)

    def _imu(self, k: int) -> None:
        """At an interval's last step publish the rate output (sampled, or averaged), stamped t_k, in rad/s."""
        assert self._publish_imu is not None and self._estimator is not None
        if self._averager is not None:
            rate, sd = self._estimator.output()
            mean = self._averager.add(rate)
        elif (k + 1) % self._imu_every == 0:
            mean, sd = self._estimator.output()
        else:
            mean = None
        if mean is not None:
            omega0 = self.cfg.physical.omega0
            variance = published_variance(sd, omega0, self._imu_variance)
            self._publish_imu(self._imu_codec.encode(k * self.cfg.dt_ns, mean * omega0, variance))

    def _publish(self, k: int, theta: list[float], sd: Vector | None) -> None:
        uncertainty = NO_UNCERTAINTY if sd is None else sd.tolist()
        self._publish_raw(self.codecs.estimates.encode(k * self.cfg.dt_ns, theta + uncertainty))


def main(args: Sequence[str] | None = None) -> int:
    """Run the estimator in its own process."""
    return main_for(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
