"""plant_node: integrates the gyroscope over each control period once u_k arrived.

Publishes ``state`` (q, q̇ at t_k) and ``/clock`` (t_k); subscribes to ``control``. Behind a pick-off
(``readout.*``) it also publishes ``measured_position`` (y_k), which the Kalman filter reads; ``state`` is then
the truth, which no node of the loop reads. With ``actuator.*`` the force is the DAC's code times the drive
voltage's noise.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gyro_estimator.kalman import DELAY_X, DELAY_Y, HALF_CODES, LSB, SIGMA
from gyro_sim.core.actuator import ActuatorStream
from gyro_sim.core.disturbance import DisturbanceTable
from gyro_sim.core.lookahead import StreamRows
from gyro_sim.core.model import Vector
from gyro_sim.core.parameters import RECORDER_WINDOW, ParameterError, as_bool, as_float, as_int, read_parameter_file
from gyro_sim.core.plant import Propagator
from gyro_sim.core.rate_profile import first_period
from gyro_sim.core.readout import ReadoutStream, measured_position, quantised
from gyro_sim.core.safety import state_diverged
from gyro_sim.core.thermal import ThermalTable
from gyro_sim.loop import warmup
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.kalman import pick_off_settings
from gyro_sim.loop.members import actuator_settings, delay_flicker
from gyro_sim.ros.cdr import CdrError, decode_vector3_stamped, stamp_ns
from gyro_sim.ros.graph_names import subscriber_nodes
from gyro_sim.ros.loop_node import LoopNode, Rejected
from gyro_sim.ros.qos import INPUT_QOS, LOOP_QOS
from gyro_sim.ros.runtime import main_for, params_files, raw_publisher
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import (
    CLOCK,
    CLOCK_CODEC,
    CONTROL,
    ESTIMATES,
    MEASURED,
    PROGRESS,
    PROGRESS_EVERY,
    RATE_APPLIED,
    RATE_INPUT,
    STATE,
)
from gyro_sim.ros.watchdog import WatchedTopic


def recorder_in(files: list[str]) -> bool:
    """Does a params file give the recorder a bag (``recorder.path`` in a recorder_node or ``/**`` block)?"""
    for path in files:
        try:
            blocks = read_parameter_file(path)
        except ParameterError:
            continue
        for node, block in blocks.items():
            if (node == "/**" or node.rsplit("/", 1)[-1] == "recorder_node") and block.get("recorder.path"):
                return True
    return False


class PickOffSide:
    """The plant's side of the pick-off: y_k of x_k (``measured_position``, the compiled loop's kernel and draws).

    Args:
        cfg: The run's configuration (its ``readout``).
    """

    def __init__(self, cfg: LoopConfig) -> None:
        pick = cfg.readout
        assert pick is not None
        settings = pick_off_settings(cfg)
        self._sigma, self._lsb, self._half_codes = settings[SIGMA], settings[LSB], settings[HALF_CODES]
        self._delay_x, self._delay_y = settings[DELAY_X], settings[DELAY_Y]
        self._omega0 = cfg.physical.omega0
        self._noise = StreamRows(ReadoutStream(pick.seed).block_into, 2)
        flicker = delay_flicker(cfg)
        self._flicker = StreamRows(flicker.block_into) if flicker is not None else None
        self.u_prev = (0.0, 0.0)
        """u_{k−1} as the controller sent it (the delay's q̈ is under it)."""
        self.clipped = 0
        """Samples the ADC clipped (either axis)."""

    def sample(self, k: int, x: Vector, propagator: Propagator) -> tuple[float, float]:
        """y_k of x_k, with the true plant's Ω_z of the last period."""
        z = self._noise.at_step(k)
        delay_y = self._delay_y
        if self._flicker is not None:  # y's delay wanders: ω0·δτ_k
            delay_y = delay_y + self._omega0 * float(self._flicker.at_step(k))
        y0, y1, clipped = measured_position((float(x[0]), float(x[1]), float(x[2]), float(x[3])), float(z[0]),
                                            float(z[1]), self._sigma, self._delay_x, delay_y, self._lsb,
                                            self._half_codes, propagator.damping, propagator.stiffness,
                                            propagator.rate, self.u_prev)
        self.clipped += bool(clipped)
        return y0, y1


class ActuatorSide:
    """The force that reaches the proof mass: the DAC's codes (checked) times 1 + the drive voltage's noise.

    Args:
        cfg: The run's configuration (its ``actuator``).
    """

    def __init__(self, cfg: LoopConfig) -> None:
        a = cfg.actuator
        assert a is not None
        self._lsb, self._half_codes, self._sigma = (float(v) for v in actuator_settings(cfg))
        self._noise = StreamRows(ActuatorStream(a.seed).block_into, 2) if a.noise > 0.0 else None

    def force(self, k: int, u: Vector) -> Vector:
        """F_k of the controller's u_k (the DAC's output).

        Raises:
            ValueError: if u_k is not on the DAC's grid (a controller without ``actuator.bits``).
        """
        if self._lsb > 0.0:
            for axis in range(2):
                if quantised(float(u[axis]), self._lsb, self._half_codes)[0] != u[axis]:
                    raise ValueError(f"u = {u[axis]!r} on axis {'xy'[axis]} is not a code of the {self._lsb:g} DAC "
                                     "(actuator.bits): give the actuator's parameters to every node (the /** block)")
        if self._noise is None:
            return u
        z = self._noise.at_step(k)
        return np.array([u[0] * (1.0 + self._sigma * z[0]), u[1] * (1.0 + self._sigma * z[1])])


class PlantNode(LoopNode):
    """The plant of eq. (6) with the true D, K, Ω and the disturbance d."""

    group = "plant"
    node_name = "plant_node"
    draws_run_id = True
    passes_stops_on = True

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; it starts step 0 once its peers are matched."""
        super().__init__(**kwargs)
        cfg = self.cfg
        self.started = False
        self._rate_input = cfg.rate.kind == "topic"
        self._propagator = Propagator(cfg.plant, cfg.dt, cfg.substeps, None if self._rate_input else cfg.rate_table(),
                                      None if cfg.thermal is None else cfg.thermal.factor, cfg.drift_table(),
                                      None if cfg.drift is None else cfg.drift.array)
        self._thermal = None if cfg.thermal is None else ThermalTable(cfg.thermal.seed)
        self._input_first: list[int] = []  # 'topic' profile: the samples accepted (first period, rate)
        self._input_rad_s: list[float] = []  # as received (also sent on 'angular_rate_applied')
        self._applied = -1  # index of the sample in effect (-1: none yet, physical.omega_z)
        self._input_required = as_bool(self.values["rate.input_required"])
        self._held_force: Vector | None = None  # u_k + d_k waiting for the rate of period k
        self._disturbance = DisturbanceTable(cfg.disturbance, cfg.dt)  # O(1) in the horizon
        self._x = cfg.initial_state.copy()
        self._pick_off = PickOffSide(cfg) if cfg.readout is not None else None
        self._actuator = ActuatorSide(cfg) if cfg.actuator is not None else None
        warmup.plant(cfg)  # load the compiled step before the first one
        self._k = 0
        self._recorded = -1
        self._recorder_ready = False  # its first progress (t = 0): its readers of every loop topic are matched
        self._window = as_int(self.values["lockstep.recorder_window"])
        self._subscribers = as_int(self.values["lockstep.subscribers"])
        self._max_state = as_float(self.values["safety.max_state"])
        if 0 < self._window < PROGRESS_EVERY:
            raise ParameterError(f"parameter 'lockstep.recorder_window' = {self._window} is below "
                                 f"{PROGRESS_EVERY}; allowed: -1, 0 or {PROGRESS_EVERY} to {RECORDER_WINDOW}")
        self._grace = as_float(self.values["lockstep.recorder_grace"])
        # A params file of this process that gives the recorder a bag says that a recorder takes part.
        self._recorder_expected = self._window < 0 and recorder_in(params_files(self.arguments))
        self._ready_at: float | None = None  # auto window: when the other peers were all there
        self.final_state: Vector | None = None
        self.started_at: float | None = None  # monotonic time of step 0 and of the last step
        self.finished_at: float | None = None
        self._state_pub = self.create_publisher(JointState, STATE, LOOP_QOS)
        self._clock_pub = self.create_publisher(Clock, CLOCK, LOOP_QOS)
        self._publish_state, self._publish_clock = raw_publisher(self._state_pub), raw_publisher(self._clock_pub)
        # Behind a pick-off the loop reads 'measured_position'; 'state' is the truth, for the analysis.
        self._loop_pub = self._state_pub
        if self._pick_off is not None:
            self._loop_pub = self.create_publisher(JointState, MEASURED, LOOP_QOS)
            self._publish_measured = raw_publisher(self._loop_pub)
        self._loop_topic = self._loop_pub.topic_name.rsplit("/", 1)[-1]
        if self._pick_off is not None:  # the controller reads the filter's 'observed_state', not y_k
            self._subscribers = max(self._subscribers - 1, 1)  # the filter, at least
        self._control_sub = self.loop_subscription(WrenchStamped, CONTROL, self._on_control)
        self._progress_sub = (self.loop_subscription(Header, PROGRESS, self._on_progress)
                              if self._window else None)  # -1 (find out) subscribes too
        if self._rate_input:  # a driver's frame id is its own: not attributed
            self.loop_subscription(Vector3Stamped, RATE_INPUT, self._on_rate_input, INPUT_QOS, attributed=False)
            self._publish_applied = raw_publisher(self.create_publisher(Vector3Stamped, RATE_APPLIED, INPUT_QOS))
        self.watchdog.progressed(f"{self._subscribers} subscribers of '{self._loop_topic}' and a publisher of "
                                 f"'{CONTROL}'")
        self._start_timer = steady_timer(self, 0.01, self._try_start)

    @property
    def progress_step(self) -> int:
        """The step whose control the plant waits for."""
        return self._k

    def diagnostic_values(self) -> dict[str, str]:
        """Step, and how far the recorder's confirmation lags (with a recorder window)."""
        values = super().diagnostic_values()
        if self._pick_off is not None:
            values["position_clipped"] = str(self._pick_off.clipped)
        if self._window > 0:
            values["recorder_backlog"] = str(max(self._k - 1 - self._recorded, 0))
        return values

    def describe(self) -> str:
        """The rate profile and the disturbance."""
        d = self.cfg.disturbance
        thermal = "" if self.cfg.thermal is None else f", thermal noise at {self.cfg.thermal.temperature:g} K"
        if self.cfg.drift is not None:
            drift = self.cfg.drift
            thermal += f", temperature drift {drift.temperature_std:g} K over {drift.time_constant:g} s"
            if drift.thermal_time > 0.0:
                thermal += f" through a die of thermal time {drift.thermal_time:g} s"
        return (f"rate profile {self.cfg.rate.kind}, Omega_z = {self.cfg.physical.omega_z:g} rad/s, noise std "
                f"{d.noise_std:g}, step {list(d.step_amplitude)}{thermal}")

    def watched(self) -> tuple[WatchedTopic, ...]:
        """The controller's ``control`` (required), the estimator's ``estimates``, a required rate input."""
        watched: tuple[WatchedTopic, ...] = (WatchedTopic(CONTROL, WrenchStamped, "the controller", True),
                   WatchedTopic(ESTIMATES, JointState, "the estimator", False))
        if self.cfg.rate.kind == "topic" and as_bool(self.values["rate.input_required"]):
            watched += (WatchedTopic(RATE_INPUT, Vector3Stamped, "the rate driver", True),)
        return watched

    @property
    def step(self) -> int:
        """Index of the step whose control the plant waits for."""
        return self._k

    def peers_report(self) -> str:
        """Before step 0: which subscribers of 'state' are there."""
        if self.started:
            return ""
        subs = subscriber_nodes(self, self._loop_topic)
        return (f"; subscribers of '{self._loop_topic}': {', '.join(subs) or 'none'} "
                f"({len(subs)} of {self._subscribers})")

    def _try_start(self) -> None:
        subscribers = self._loop_pub.get_subscription_count()
        if subscribers < self._subscribers or self._control_sub.get_publisher_count() < 1:
            return
        recorder = self._progress_sub is not None and self._progress_sub.get_publisher_count() >= 1
        if self._window < 0:  # find out whether a recorder takes part
            now = time.monotonic()
            self._ready_at = self._ready_at or now
            if recorder and subscribers >= self._subscribers + 1:
                self._window = RECORDER_WINDOW
                self.logger.info(f"a recorder is there: each step waits for it to confirm step k - {RECORDER_WINDOW}")
            elif self._recorder_expected:
                self.watchdog.progressed("the recorder (a params file gives recorder_node a recorder.path)")
                return
            elif now - self._ready_at < self._grace:
                self.watchdog.progressed("a recorder (for {:g} s more), or none", self._grace - (now - self._ready_at))
                return
            else:
                self._window = 0
                self.logger.info(f"no recorder within lockstep.recorder_grace = {self._grace:g} s: "
                                 "starting without one")
        elif self._window > 0 and not recorder:
            return
        if self._window > 0 and not self._recorder_ready:
            # Under load the recorder's other readers can match seconds after its 'state' reader; started
            # before, the loop would wait at the window under the (short) lockstep timeout, not this one.
            self.watchdog.progressed("'{}' from the recorder: ready (its readers of the loop topics matched)",
                                     PROGRESS)
            return
        self._start_timer.cancel()
        self.started = True
        self.started_at = time.monotonic()
        self._advance()

    def _advance(self) -> None:
        k = self._k
        if self._window > 0 and k - self._window > self._recorded:
            self.watchdog.progressed("'{}' from the recorder (step {})", PROGRESS, k - self._window)
            return
        if self.apply_pending(k):
            self._max_state = as_float(self.values["safety.max_state"])
        stamp = k * self.cfg.dt_ns
        self._publish_clock(CLOCK_CODEC.encode(stamp))
        self._publish_state(self.codecs.state.encode(stamp, self._x))
        if self._pick_off is not None:
            y = self._pick_off.sample(k, self._x, self._propagator)
            self._publish_measured(self.codecs.measured.encode(stamp, y))
        self.watchdog.progressed("'{}' (u at step {}) from the controller", CONTROL, k)

    def _refuse(self, k: int, kind: str, detail: str) -> None:
        """In lockstep a bad control cannot be skipped: count it and stop the run."""
        self.reject(CONTROL, kind, detail)
        self.fail(f"rejected '{CONTROL}' at step {k}: {kind} ({detail}); refusing to integrate it")

    def _on_progress(self, raw: bytes) -> None:
        """The recorder's progress: a rising sequence of steps it holds, every ``PROGRESS_EVERY``.

        Anything else (a step already confirmed, one the plant has not reached, off the sequence) is not
        the recorder's: with a second publisher on the topic (a second recorder, a node that copies the run
        id), ``reject`` stops the run, naming both; before, the plant followed whichever came.
        """
        step, rest = divmod(stamp_ns(raw), self.cfg.dt_ns)
        if rest or (self._recorder_ready and step <= self._recorded + 1) or step > self._k + 1 or (
                step % PROGRESS_EVERY and step != self.cfg.steps):
            self.reject(PROGRESS, "out of the recorder's sequence",
                        f"step {step} after step {self._recorded + 1}, while the plant is at step {self._k}")
            return
        waiting = self._window > 0 and self._k - self._window > self._recorded
        self._recorded = step - 1
        self._recorder_ready = True
        if waiting and self.started and not self.finished.done():
            self._advance()

    def _on_rate_input(self, raw: bytes) -> None:
        """A sample of the true rate (vector.z [rad/s]), acting from the first period at or after its stamp."""
        try:
            stamp, (_, _, rate) = decode_vector3_stamped(raw)
        except CdrError as exc:
            self.reject(RATE_INPUT, "wrong layout", str(exc))
            return
        first = first_period(stamp, self.cfg.dt_ns)
        if not math.isfinite(rate) or (self._input_first and first < self._input_first[-1]):
            self.reject(RATE_INPUT, "non-finite or out of order", f"stamp {stamp} ns, {rate} rad/s")
            return
        if not self._input_first and first > self._k:
            # A publisher keeps only its history depth for a subscriber that joins later: a driver 40,000
            # samples ahead with depth 10,000 lost its first 30,000, and the run went on at the offset.
            offset = self.cfg.rate.offset * self.cfg.physical.omega0
            self.logger.warning(f"the first sample on '{RATE_INPUT}' acts from period {first} (stamp {stamp} ns); "
                                f"periods {self._k} to {first - 1} run at Omega_z = {offset:g} rad/s. If the driver "
                                "published earlier samples, they were lost: a publisher keeps only its QoS depth "
                                "for a subscriber that joins later (publish at most that many ahead)")
        self._input_first.append(first)
        self._input_rad_s.append(rate)
        if self._held_force is not None and not self.finished.done():
            self._integrate(self._held_force)

    def _input_rate(self, k: int) -> float | None:
        """Ω_z of period k from the input samples; None while a required later sample may still change it.

        A sample that came late (stamped before t_k) acts from period k; one superseded before its period
        never acts. So the bag's account of Ω_z(t) is what the plant sends on 'angular_rate_applied' when
        the sample in effect changes, stamped at the period it acts from.
        """
        if self._input_required and (not self._input_first or self._input_first[-1] < k):
            return None
        i = bisect.bisect_right(self._input_first, k) - 1  # as RateProfile.at_periods, for one period
        if i != self._applied:
            self._applied = i
            self._publish_applied(self.codecs.rate_applied.encode(k * self.cfg.dt_ns, (0.0, 0.0,
                                                                                       self._input_rad_s[i])))
        return self._input_rad_s[i] / self.cfg.physical.omega0 if i >= 0 else self.cfg.rate.offset

    def _on_control(self, raw: bytes) -> None:
        if self.finished.done():
            return
        k = self._k
        try:
            _, force = self.decode_step(self.codecs.control, raw, k, k)
        except Rejected as r:
            self._refuse(k, r.kind, r.detail)
            return
        u = np.array(force[:2])
        if self._pick_off is not None:
            self._pick_off.u_prev = (float(u[0]), float(u[1]))
        if self._actuator is not None:
            try:
                u = self._actuator.force(k, u)
            except ValueError as exc:
                self._refuse(k, "off the DAC's grid", str(exc))
                return
        self._integrate(u + self._disturbance.at_step(k))

    def _integrate(self, force: Vector) -> None:
        """x_k → x_{k+1} under the held force (and, for 'topic', once the rate of period k is known)."""
        k = self._k
        rate = None
        if self._rate_input:
            rate = self._input_rate(k)
            if rate is None:
                self._held_force = force
                self.watchdog.progressed("'{}' stamped at or after step {}", RATE_INPUT, k)
                return
            self._held_force = None
        self._x = self._propagator.step(self._x, force, k, rate,
                                        None if self._thermal is None else self._thermal.at_step(k))
        norm = float(np.sqrt(self._x @ self._x))  # a bound of 1e300 has no square in a double
        if not norm <= self._max_state:  # also catches NaN and inf
            self.fail(state_diverged(k + 1, self._x, self._max_state))
            return
        self._k = k + 1
        if self._k == self.cfg.steps:
            self.final_state = self._x
            self.finished_at = time.monotonic()
            assert self.started_at is not None  # set at step 0
            wall = self.finished_at - self.started_at
            self.logger.info(f"{self._k} steps in {wall:.3f} s = {self._k / wall:.0f} steps/s")
            self.finish()
        else:
            self._advance()


def main(args: Sequence[str] | None = None) -> int:
    """Run the plant in its own process."""
    return main_for(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
