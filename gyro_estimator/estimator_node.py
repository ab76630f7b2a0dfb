"""estimator_node: on each state x_k, advances θ_k → θ_{k+1} and publishes θ_{k+1} at once.

Subscribes to ``state``; publishes ``estimates`` θ_k = (D̂, K̂, Ω̂), stamped t_k.
θ_{k+1} depends only on x_k and θ_k, so it is sent one step ahead: the
controller has it before x_{k+1} arrives, and the estimator is off the critical
path of the lockstep (plant → controller → plant). θ_0 goes out with x_0.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from gyro_estimator.adaptive import update_estimates
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.model import ESTIMATE_NAMES, to_vector
from gyro_sim.core.parameters import as_float
from gyro_sim.core.reference import ReferenceTable
from gyro_sim.ros.loop_node import LoopNode, Rejected
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import main_for, raw_publisher
from gyro_sim.ros.topics import ESTIMATES, ESTIMATES_CODEC, STATE, STATE_CODEC
from gyro_sim.ros.watchdog import WatchedTopic


class EstimatorNode(LoopNode):
    """The adaptive laws of eq. (16) driven by the tracking error e2."""

    group = "estimator"
    node_name = "estimator_node"

    def __init__(self, **kwargs: Any) -> None:
        """Create the node with θ_0 from ``initial_estimate.*``."""
        super().__init__(**kwargs)
        self._estimate = self.cfg.initial_estimate
        self._k = 0
        self._reference = ReferenceTable(self.cfg.reference, self.cfg.dt)
        self._estimates_pub = self.create_publisher(JointState, ESTIMATES, LOOP_QOS)
        self._publish_raw = raw_publisher(self._estimates_pub)
        self.create_subscription(JointState, STATE, self._on_state, LOOP_QOS, raw=True)
        self.watchdog.progressed("'{}' from the plant", STATE)

    def watched(self) -> tuple[WatchedTopic, ...]:
        """The plant's ``state``."""
        return (WatchedTopic(STATE, JointState, "the plant", True),)

    def _on_state(self, raw: bytes) -> None:
        if self.finished.done():
            return
        k = self._k
        try:
            _, values = self.decode_step(STATE_CODEC, raw, k, k)
        except Rejected as r:
            self.reject(STATE, r.kind, r.detail)
            return
        cfg = self.cfg
        if self.apply_pending(k):
            cfg = self.cfg
        if k == 0:
            self._publish(0)
        q, dq = np.array(values[:2]), np.array(values[2:])
        err = tracking_errors(q, dq, self._reference.at_step(k), cfg.control_gains.c1)
        self._estimate = update_estimates(self._estimate, q, dq, err.e2, cfg.adaptation_gains, cfg.dt)
        theta = to_vector(self._estimate)
        bound = as_float(self.values["safety.max_estimate"])
        if not all(abs(v) <= bound for v in theta):  # also catches NaN and inf
            self.fail(f"the estimates diverged at step {k + 1}: {dict(zip(ESTIMATE_NAMES, theta, strict=True))} "
                      f"(bound safety.max_estimate = {bound:g})")
            return
        self._k = k + 1
        if self._k == cfg.steps:
            self.finish()
        else:
            self._publish(self._k)
            self.watchdog.progressed("'{}' of step {} from the plant", STATE, self._k)

    def _publish(self, k: int) -> None:
        self._publish_raw(ESTIMATES_CODEC.encode(k * self.cfg.dt_ns, to_vector(self._estimate)))


def main(args: Sequence[str] | None = None) -> int:
    """Run the estimator in its own process."""
    return main_for(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
