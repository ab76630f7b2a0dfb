"""The controller of one gyro, as the controller node runs it: the law's per-message step.

The law's step kernel (``ControlLaw.step``) is compiled with the reference and the error signals
into one call per message (``gyro_sim.loop.compiled.law_controller``), the same kernel the compiled
loop inlines, so the node and the loop compute the same bits.

For the laws on a model, ``correction.gamma`` > 0 makes the law adapt a correction δ by the paper's
law, eq. (16), driven by its own e2, and compute u with θ̂ + δ. The estimator's θ̂ is then free to be
the best estimate of the plant (least squares), while δ gives the loop the adaptive feedback the
paper's design has: under noise the gradient law's wandering estimates act as extra loop gain (a
frozen model tracks 2× worse), and under the hold its D̂ settles where the held u is right on average.
"""

from __future__ import annotations

import numpy as np

from gyro_controller.laws import LawConfig
from gyro_sim.core.model import Vector
from gyro_sim.core.readout import quantised
from gyro_sim.loop.compiled import law_controller
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import actuator_settings


class Controller:
    """u_k of one gyro from x_k and the received model (estimates or nominal), one law's step per message.

    With ``actuator.bits`` the force is the DAC's code (``quantised``), as the compiled loop writes it.

    Args:
        cfg: The run's configuration: its ``law``, reference, gains and control period.
    """

    def __init__(self, cfg: LoopConfig) -> None:
        self._law = cfg.law
        self._reference, self._dt = cfg.reference, cfg.dt
        self._step = law_controller(self._law)
        self.retune(cfg)
        self.state = np.ascontiguousarray(self._law.initial_state(cfg), dtype=np.float64)
        """The law's state: δ, what it adds to the received D̂, K̂, Ω̂_z (zero while off), or the
        force-to-rebalance loop's (``gyro_controller.ftr``)."""
        self._u = np.empty(2)
        lsb, half_codes, _ = (float(v) for v in actuator_settings(cfg))
        self._dac = (lsb, half_codes) if lsb > 0.0 else None
        self.force_clipped = 0
        """Periods whose force the DAC clipped (either axis)."""

    def retune(self, cfg: LawConfig) -> None:
        """Take run-time changes of the gains (from the next step on)."""
        self._c1 = np.ascontiguousarray(cfg.control_gains.c1, dtype=np.float64)
        self._gains = np.ascontiguousarray(self._law.gains(cfg), dtype=np.float64)

    def control(self, k: int, x: Vector, theta: Vector) -> Vector:
        """u_k for the state x_k = [q, q̇] and the model θ (9 entries)."""
        ref = self._reference
        self._step(k, x, ref.amplitude, ref.frequency, ref.phase, self._c1, theta, self.state, self._gains,
                   self._dt, self._u)
        if self._dac is not None:  # the DAC: the loop knows the rounded force it wrote
            ux, clip_x = quantised(float(self._u[0]), *self._dac)
            uy, clip_y = quantised(float(self._u[1]), *self._dac)
            self._u[0], self._u[1] = ux, uy
            self.force_clipped += bool(clip_x or clip_y)
        return self._u.copy()
