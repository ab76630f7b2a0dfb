"""gyro_node: a virtual gyro a robot can use live — the whole loop in one node, paced to the node's clock.

Plant, law and estimator of every axis (``gyro.axes``: one device or a triad) run on the compiled core
(``gyro_sim.loop.live``) with the same parameter files as the graph, advanced in blocks of whole 'imu'
intervals to the step the clock has reached: wall time, or ``/clock`` with ``use_sim_time`` (as a
simulator's sensor follows it). It never skips a control period: when it cannot keep up it says so once
and counts how far behind it is (``/diagnostics``). The true rate is the robot's (``gyro.truth_topic``:
sensor_msgs/Imu, nav_msgs/Odometry or geometry_msgs/Vector3Stamped, applied by stamp) or the rate
profile. Output: sensor_msgs/Imu on ``imu`` as REP 145 asks, stamped with the clock time of the sample.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterValueException, InvalidTopicNameException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from gyro_sim.bag.imu import ImuStreamBag
from gyro_sim.bag.paths import check_bag_path
from gyro_sim.core.parameters import GYRO_AXES, ParameterError, Value, as_float, as_str
from gyro_sim.loop.live import TRUTH_AHEAD_S, LiveGyro
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import ClockCodec, ImuCodec
from gyro_sim.ros.diagnostics import DIAGNOSTICS, PERIOD, publish_status
from gyro_sim.ros.parameters import declare_parameters
from gyro_sim.ros.qos import STOP_QOS
from gyro_sim.ros.runtime import ProcessNode, main_for, raw_publisher
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import CLOCK, IMU

IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
"""'imu': reliable (a best-effort reader, as robot stacks' sensor-data QoS, matches it too), volatile; 1,000 kept
for a reader that lags (1 s at 1 kHz; the bursts of a gyro catching up on its clock)."""
TRUTH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""The truth topic's reader; ``qos_overrides.<topic>.subscription.reliability: best_effort`` for a best-effort
publisher (set in a params file)."""
TRUTH_MESSAGES: dict[str, tuple[type[Any], Callable[[Any], tuple[Any, Any]]]] = {
    "imu": (Imu, lambda m: (m.header.stamp, m.angular_velocity)),
    "odometry": (Odometry, lambda m: (m.header.stamp, m.twist.twist.angular)),
    "vector3": (Vector3Stamped, lambda m: (m.header.stamp, m.vector)),
}
"""``gyro.truth_type`` → the message class and (stamp, angular velocity) of a message."""
TICK_S = 1e-3
"""Wall time between two looks at the clock [s]: a sample waits at most this long for its block to be run (then
the block's compute: ~1.7 ms for a triad of FTR at 300 K at 400 Hz)."""
MAX_CALL_S = 0.05
"""Clock time [s] one callback advances at most, so the executor keeps serving the robot's samples."""
PENDING_MAX = 100_000
"""True-rate samples kept before the clock starts (100 s of a 1 kHz ground truth)."""
BEHIND_WARN_S = 0.1
"""The gyro is late (WARN, said once) when it is this far behind its clock [s]."""


class GyroNode(ProcessNode):
    """The live gyro; ``finished`` holds its exit code (0 at ``gyro.duration``, 1 on a divergence)."""

    node_name = "gyro_node"

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters and build the loops; raises ParameterError before any step on a bad value."""
        super().__init__(**kwargs)
        self.values: dict[str, Value] = declare_parameters(self, SCHEMA, "gyro")
        bag = as_str(self.values["gyro.bag"])
        if bag:
            check_bag_path(Path(bag), "parameter 'gyro.bag'")
        self.gyro = LiveGyro(self.values)
        gyro = self.gyro
        self.warm_s = gyro.warm()  # before the clock starts: else the first block is a second behind
        """Seconds the compiled loop took to load."""
        self._axis_index = [GYRO_AXES.index(a) for a in gyro.axes]
        self._codec = ImuCodec(as_str(self.values["imu.frame_id"]))
        self._publish_imu = raw_publisher(self.create_publisher(Imu, IMU, IMU_QOS))
        self.bag: ImuStreamBag | None = None
        """Where the 'imu' messages are also written (``gyro.bag``), if anywhere."""
        if bag:
            self.bag = ImuStreamBag(Path(bag), self.values, self.get_fully_qualified_name())
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.start_ns: int | None = None
        """The clock time [ns] of period 0 (wall: at start; sim: the first ``/clock``)."""
        self._clock_ns = 0  # sim: the newest /clock
        self._clock_codec = ClockCodec()
        # truth samples before the start (sim time: before the first /clock), the newest PENDING_MAX
        self._pending: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=PENDING_MAX)
        duration = as_float(self.values["gyro.duration"])
        self._end = round(duration * 1e9) // gyro.dt_ns if duration > 0.0 else None
        self.published = 0
        """'imu' messages sent."""
        self.pending_dropped = 0
        """True-rate samples dropped before the start (more than ``PENDING_MAX`` came before the first /clock)."""
        self.behind_s = 0.0
        """How far the loop is behind its clock [s of clock time] after the last advance."""
        self.max_behind_s = 0.0
        self._warned = False
        self._report_at, self._report_k = time.monotonic(), 0
        self.real_time_factor = 0.0
        """Clock time the loop advanced per second of wall time, over the last report period (1: it keeps up)."""
        self.capacity = 0.0
        """Clock time the loop advances per second of its own compute (the most real-time factor it could give)."""
        self._busy_s, self._report_busy = 0.0, 0.0
        self.last: tuple[Any, Any] | None = None  # the newest sample's rates and variances, per axis
        if gyro.truth is not None:
            cls, self._read_truth = TRUTH_MESSAGES[as_str(self.values["gyro.truth_type"])]
            try:
                self.create_subscription(cls, gyro.truth_topic, self._on_truth, TRUTH_QOS,
                                         qos_overriding_options=QoSOverridingOptions.with_default_policies())
            except (InvalidTopicNameException, InvalidParameterValueException) as exc:
                raise ParameterError(f"parameter 'gyro.truth_topic' = {gyro.truth_topic!r}: "
                                     f"{str(exc).splitlines()[0]}; allowed: a ROS topic name") from None
        if self.sim_time:
            self.create_subscription(Clock, CLOCK, self._on_clock, TRUTH_QOS, raw=True)
        else:
            self.start_ns = self.get_clock().now().nanoseconds
        self._timer = steady_timer(self, TICK_S, self._advance)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, STOP_QOS)
        self._report_timer = steady_timer(self, PERIOD, self.report)
        self.add_on_set_parameters_callback(self._refuse_changes)  # last: the QoS overrides are declared above

    def _refuse_changes(self, params: list[Parameter]) -> SetParametersResult:
        return SetParametersResult(successful=False, reason="gyro_node takes its parameters at start: restart it "
                                   "with the new values")

    @property
    def truth_received(self) -> int:
        """The robot's samples taken so far (those before the start included)."""
        truth = self.gyro.truth
        taken = truth.received + truth.superseded + truth.rejected if truth is not None else 0
        return len(self._pending) + self.pending_dropped + taken

    def startup_line(self) -> str:
        """What the gyro is and what it follows."""
        cfg, gyro = self.gyro.cfgs[0], self.gyro
        rate = (f"the true rate from '{self.resolve_topic_name(gyro.truth_topic)}' "
                f"({as_str(self.values['gyro.truth_type'])})" if gyro.truth is not None else
                f"the rate profile '{cfg.rate.kind}' ({cfg.physical.omega_z:g} rad/s at t = 0)")
        return (f"gyro axes {gyro.axes}: law {cfg.law.name} + {cfg.estimator_method}, 'imu' at "
                f"{1e9 / (gyro.every * gyro.dt_ns):g} Hz on '{self.resolve_topic_name(IMU)}' (frame "
                f"'{self._codec.frame_id}'), {rate}, paced to "
                + ("/clock (use_sim_time)" if self.sim_time else "wall time")
                + f"; compiled loop loaded in {self.warm_s:.2f} s")

    def summary_line(self) -> str:
        """What the gyro did."""
        return (f"{self.published} 'imu' messages, {self.gyro.k} control periods; at most "
                f"{self.max_behind_s:.3f} s behind the clock")

    def close_outputs(self) -> None:
        """End the loop's tabulating thread; finish the bag."""
        self.gyro.close()
        if self.bag is not None:
            self.bag.close()
            self.logger.info(f"bag {as_str(self.values['gyro.bag'])}: {self.bag.written} 'imu' messages")
            self.bag = None

    def _on_clock(self, raw: bytes) -> None:
        now = self._clock_codec.decode(raw)
        if self.start_ns is None:
            self.start_ns = now
            for stamp, vector in self._pending:
                self._take_truth(stamp, vector)
            self._pending.clear()
        self._clock_ns = max(self._clock_ns, now)  # a clock that goes back waits until it passes again
        self._advance()

    def _on_truth(self, msg: Any) -> None:
        stamp, w = self._read_truth(msg)
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        vector = (float(w.x), float(w.y), float(w.z))
        if self.start_ns is None:
            self.pending_dropped += len(self._pending) == PENDING_MAX  # the oldest goes
            self._pending.append((stamp_ns, vector))
        else:
            self._take_truth(stamp_ns, vector)

    def _take_truth(self, stamp_ns: int, vector: tuple[float, float, float]) -> None:
        truth = self.gyro.truth
        assert truth is not None and self.start_ns is not None
        before = truth.rejected
        self.gyro.add_truth(stamp_ns - self.start_ns, vector)
        if truth.rejected > before and before == 0:
            self.logger.warning(f"rejected a true-rate sample on '{self.gyro.truth_topic}' (stamp {stamp_ns} ns, "
                                f"{vector} rad/s): a rate that is not finite or a stamp more than "
                                f"{TRUTH_AHEAD_S:g} s after the clock; further ones are only counted (truth_rejected)")

    def _target(self) -> int | None:
        """The periods the clock asks for: those whose state's time has come (t_k <= now), or None before start."""
        if self.start_ns is None:
            return None
        now = self._clock_ns if self.sim_time else self.get_clock().now().nanoseconds
        target = max(now - self.start_ns, -1) // self.gyro.dt_ns + 1
        return target if self._end is None else min(target, self._end)

    def _advance(self) -> None:
        if self.finished.done():
            return
        target = self._target()
        if target is None:
            return
        gyro = self.gyro
        end = min(target, gyro.k + round(MAX_CALL_S * 1e9) // gyro.dt_ns)
        while gyro.k + gyro.block <= end:  # block by block: a catch-up publishes each sample as soon as it is run
            started = time.perf_counter()
            periods, rates, variances = gyro.advance_to(end, limit=gyro.block)
            self._busy_s += time.perf_counter() - started
            self._publish(periods, rates, variances)
            if why := gyro.divergence():
                self.fail(f"the gyro diverged: {why}")
                return
        late = target - gyro.k  # periods the clock asks for that were not run (fewer than a block wait for it)
        self.behind_s = (late if late >= gyro.block else 0) * gyro.dt_ns * 1e-9
        self.max_behind_s = max(self.max_behind_s, self.behind_s)
        if self.behind_s > BEHIND_WARN_S and not self._warned:
            self._warned = True
            self.logger.warning(f"cannot keep up with the clock: {self.behind_s:.2f} s behind (no period is "
                                "skipped; the stamps stay the clock's, the messages come late). Fewer axes, a "
                                "faster estimator or a slower clock keep it in real time; /diagnostics shows the lag")
        if self._end is not None and gyro.k + gyro.block > self._end:
            self.finish()

    def _publish(self, periods: NDArray[np.int64], rates: NDArray[np.float64], variances: NDArray[np.float64]) -> None:
        """The 'imu' messages of one block's samples (the bag's too)."""
        for j, k in enumerate(periods.tolist()):
            r, v = [0.0, 0.0, 0.0], [ImuCodec.UNMEASURED] * 3
            for i, axis in enumerate(self._axis_index):
                r[axis], v[axis] = float(rates[i, j]), float(variances[i, j])
            stamp = self.start_ns + k * self.gyro.dt_ns
            raw = self._codec.encode_vector(stamp, r, v)
            self._publish_imu(raw)
            if self.bag is not None:
                self.bag.write(stamp, raw)
            self.published += 1
        if len(periods):
            self.last = (rates[:, -1], variances[:, -1])

    def report(self) -> DiagnosticArray:
        """Publish (and return) the gyro's status on ``/diagnostics``."""
        now, k = time.monotonic(), self.gyro.k
        advanced = (k - self._report_k) * self.gyro.dt_ns * 1e-9
        self.real_time_factor = advanced / max(now - self._report_at, 1e-9)
        if self._busy_s > self._report_busy:
            self.capacity = advanced / (self._busy_s - self._report_busy)
        self._report_at, self._report_k, self._report_busy = now, k, self._busy_s
        truth = self.gyro.truth
        level, message = DiagnosticStatus.OK, "running"
        if self.finished.done():
            failed = self.exit_code() != 0
            level = DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK
            message = self.failure or ("failed" if failed else "done")
        elif self.start_ns is None:
            message = "waiting for /clock"
        elif self.behind_s > BEHIND_WARN_S:
            level, message = DiagnosticStatus.WARN, f"{self.behind_s:.2f} s behind the clock"
        values = {"periods": str(k), "behind_s": f"{self.behind_s:.6f}", "max_behind_s": f"{self.max_behind_s:.6f}",
                  "real_time_factor": f"{self.real_time_factor:.3f}", "capacity": f"{self.capacity:.3f}",
                  "imu_published": str(self.published)}
        if truth is not None:
            values |= {"truth_received": str(truth.received), "truth_late": str(truth.late),
                       "truth_superseded": str(truth.superseded + self.pending_dropped),
                       "truth_rejected": str(truth.rejected)}
        if self.last is not None:
            for i, axis in enumerate(self.gyro.axes):
                values[f"omega_{axis}_rad_s"] = f"{float(self.last[0][i]):.9g}"
                values[f"stddev_{axis}_rad_s"] = f"{float(self.last[1][i]) ** 0.5:.6g}"
        return publish_status(self, self._diagnostics, level, message, values)


def main(args: list[str] | None = None) -> int:
    """Run the gyro in its own process (``ros2 run gyro_loop gyro_node``)."""
    return main_for(GyroNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
