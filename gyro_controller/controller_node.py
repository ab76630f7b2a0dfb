"""controller_node: computes u_k from the state and, for adaptive laws, the estimates of step k.

Subscribes to ``state`` and ``estimates``; publishes ``control``.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from gyro_controller.laws import tracking_errors
from gyro_sim.base_node import LOOP_QOS, LoopNode, Rejected, main_for, raw_publisher
from gyro_sim.model import PlantParameters, from_vector
from gyro_sim.reference import ReferenceTable
from gyro_sim.topics import CONTROL, CONTROL_CODEC, ESTIMATES, ESTIMATES_CODEC, STATE, STATE_CODEC


class ControllerNode(LoopNode):
    """Runs the law named by the ``law`` parameter (``CONTROL_LAWS``)."""

    watch_topics = ((STATE, JointState, "the plant", True), (ESTIMATES, JointState, "the estimator", True))
    group = "controller"
    node_name = "controller_node"

    def __init__(self, **kwargs) -> None:
        """Create the node."""
        super().__init__(**kwargs)
        self._next = 0  # the step whose control is due
        self._states: dict[int, tuple[float, ...]] = {}
        self._estimates: dict[int, PlantParameters] = {}
        self._reference = ReferenceTable(self.cfg.reference, self.cfg.dt)
        self._control_pub = self.create_publisher(WrenchStamped, CONTROL, LOOP_QOS)
        self._publish_control = raw_publisher(self._control_pub)
        self.create_subscription(JointState, STATE, self._on_state, LOOP_QOS, raw=True)
        if not self.cfg.law.adaptive:
            self.watch_topics = self.watch_topics[:1]  # no estimator in the loop
        else:
            self.create_subscription(JointState, ESTIMATES, self._on_estimates, LOOP_QOS, raw=True)
        self.progressed(f"'{STATE}' from the plant")

    def _on_state(self, raw: bytes) -> None:
        try:
            k, values = self.decode_step(STATE_CODEC, raw, self._next, self._next)
        except Rejected as r:
            return self.reject(STATE, r.kind, r.detail)
        self._states[k] = values
        self._step(k)

    def _on_estimates(self, raw: bytes) -> None:
        try:  # θ_{k+1} may come before x_k
            k, values = self.decode_step(ESTIMATES_CODEC, raw, self._next, self._next + 1)
        except Rejected as r:
            return self.reject(ESTIMATES, r.kind, r.detail)
        self._estimates[k] = from_vector(values)
        self._step(k)

    def _step(self, k: int) -> None:
        cfg = self.cfg
        if k not in self._states or (cfg.law.adaptive and k not in self._estimates):
            if k in self._states:
                self.progressed("'{}' of step {} from the estimator", ESTIMATES, k)
            else:
                self.progressed("'{}' of step {} from the plant", STATE, k)
            return
        if self.apply_pending(k):
            cfg = self.cfg
        values = self._states.pop(k)
        q, dq = np.array(values[:2]), np.array(values[2:])
        model = self._estimates.pop(k) if cfg.law.adaptive else cfg.nominal
        err = tracking_errors(q, dq, self._reference.at_step(k), cfg.control_gains.c1)
        u = cfg.law.compute(q, dq, err, model, cfg.control_gains)
        self._publish_control(CONTROL_CODEC.encode(k * cfg.dt_ns, u))
        self._next = k + 1
        self.progressed("'{}' of step {} from the plant", STATE, k + 1)
        if k == cfg.steps - 1:
            self.finish()


def main(args=None) -> int:
    """Run the controller in its own process."""
    return main_for(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
