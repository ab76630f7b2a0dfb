"""controller_node: computes u_k from the state and, for adaptive laws, the estimates of step k.

Subscribes to ``state`` (behind a pick-off ``observed_state``, the Kalman filter's q̂, q̇̂) and ``estimates``;
publishes ``control`` (with ``actuator.bits`` the DAC's codes).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from gyro_sim.core.model import ESTIMATE_NAMES, Vector, to_vector
from gyro_sim.loop import warmup
from gyro_sim.loop.controller import Controller
from gyro_sim.ros.loop_node import LoopNode, Rejected
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import main_for, raw_publisher
from gyro_sim.ros.topics import CONTROL, ESTIMATES, OBSERVED, STATE
from gyro_sim.ros.watchdog import WatchedTopic


class ControllerNode(LoopNode):
    """Runs the law named by the ``law`` parameter (``CONTROL_LAWS``)."""

    group = "controller"
    node_name = "controller_node"

    def __init__(self, **kwargs: Any) -> None:
        """Create the node."""
        super().__init__(**kwargs)
        self._next = 0  # the step whose control is due
        self._states: dict[int, tuple[float, ...]] = {}
        self._estimates: dict[int, Vector] = {}
        cfg = self.cfg
        self._controller = Controller(cfg)
        warmup.controller(cfg)  # load the compiled law before the first step
        self._control_pub = self.create_publisher(WrenchStamped, CONTROL, LOOP_QOS)
        self._publish_control = raw_publisher(self._control_pub)
        # Behind a pick-off the law reads the Kalman filter's q̂, q̇̂; 'state' is the truth.
        self._state_topic, self._state_source = (OBSERVED, "the estimator") if cfg.readout is not None else (
            STATE, "the plant")
        self._waiting_state = "'{}' of step {} from " + self._state_source
        self.loop_subscription(JointState, self._state_topic, self._on_state)
        if self.cfg.law.adaptive:
            self.loop_subscription(JointState, ESTIMATES, self._on_estimates)
        self.watchdog.progressed(f"'{self._state_topic}' from {self._state_source}")

    @property
    def started(self) -> bool:  # type: ignore[override]
        """True from the first control on: before it, ``lockstep.startup_timeout`` applies."""
        return self._next > 0

    @property
    def progress_step(self) -> int:
        """The step whose control is due."""
        return self._next

    def describe(self) -> str:
        """The law and its gains."""
        g = self.cfg.control_gains
        return f"law {self.cfg.law.name}, c2 = {g.c2.ravel().tolist()}, rho = {g.rho:g}"

    def diagnostic_values(self) -> dict[str, str]:
        """Step, and the periods whose force the DAC clipped (with ``actuator.bits``)."""
        values = super().diagnostic_values()
        if self.cfg.actuator is not None and self.cfg.actuator.bits > 0:
            values["force_clipped"] = str(self._controller.force_clipped)
        return values

    def watched(self) -> tuple[WatchedTopic, ...]:
        """The plant's ``state`` (behind a pick-off the filter's ``observed_state``) and the ``estimates``."""
        state = WatchedTopic(self._state_topic, JointState, self._state_source, True)
        if not self.cfg.law.adaptive:  # no estimator in the loop
            return (state,)
        return (state, WatchedTopic(ESTIMATES, JointState, "the estimator", True))

    def _on_state(self, raw: bytes) -> None:
        try:
            k, values = self.decode_step(self.codecs.state, raw, self._next, self._next)
        except Rejected as r:
            self.reject(STATE, r.kind, r.detail)
            return
        self._states[k] = values
        self._step(k)

    def _on_estimates(self, raw: bytes) -> None:
        try:  # θ_{k+1} may come before x_k
            k, values = self.decode_step(self.codecs.estimates, raw, self._next, self._next + 1)
        except Rejected as r:
            self.reject(ESTIMATES, r.kind, r.detail)
            return
        self._estimates[k] = np.array(values[:len(ESTIMATE_NAMES)])
        self._step(k)

    def _step(self, k: int) -> None:
        cfg = self.cfg
        if self.finished.done():  # failed (or done): a failed node in a graph of one process must not go on
            return
        if k not in self._states or (cfg.law.adaptive and k not in self._estimates):
            if k in self._states:
                self.watchdog.progressed("'{}' of step {} from the estimator", ESTIMATES, k)
            else:
                self.watchdog.progressed(self._waiting_state, self._state_topic, k)
            return
        if k == 0 and self._state_topic == STATE and self.count_publishers(OBSERVED):
            self.fail(f"'{OBSERVED}' has a publisher (a Kalman filter behind a pick-off), and this controller reads "
                      f"'{STATE}', the truth: give the readout.* parameters to every node (the /** block)")
            return
        if self.apply_pending(k):
            cfg = self.cfg
            self._controller.retune(cfg)
        x = np.array(self._states.pop(k))
        theta = self._estimates.pop(k) if cfg.law.adaptive else np.array(to_vector(cfg.nominal))
        u = self._controller.control(k, x, theta)
        self._publish_control(self.codecs.control.encode(k * cfg.dt_ns, u))
        self._next = k + 1
        self.watchdog.progressed(self._waiting_state, self._state_topic, k + 1)
        if k == cfg.steps - 1:
            self.finish()


def main(args: Sequence[str] | None = None) -> int:
    """Run the controller in its own process."""
    return main_for(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
