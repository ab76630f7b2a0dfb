"""A bag of a run of the compiled core, with the topics and messages the graph's recorder writes.

Per step k, stamped t_k: ``state`` (x_k), ``estimates`` (θ_k and its 1σ; adaptive laws),
``control`` (u_k), ``/clock``, and ``imu`` every ``LoopConfig.imu_periods`` steps (the rate
output, stamped at the interval's last state, as the estimator node sends it);
``run_parameters`` holds one document per node group. The documents name their writer
(``/gyro_simulate/<group>``), not the graph's nodes, so that a bag says what made it. No rclpy:
rosbags and the project's CDR codecs.
"""

from __future__ import annotations

import secrets
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.estimators import ESTIMATORS
from gyro_estimator.rate_output import RateAverager, published_variance
from gyro_sim.bag.connections import encode_string
from gyro_sim.bag.imu import GROUPS, ImuStreamBag
from gyro_sim.bag.writer import BagWriter
from gyro_sim.core.parameters import LOOP_DEPTH, as_float, as_str
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import ImuCodec
from gyro_sim.ros.topics import (
    CLOCK,
    CLOCK_CODEC,
    CONTROL,
    ESTIMATES,
    IMU,
    IMU_TYPE,
    LOOP_TOPICS,
    PARAMETERS,
    PARAMETERS_TYPE,
    STATE,
    run_codecs,
    run_parameters_text,
)

WRITER = "/gyro_simulate"


def write_bag(path: Path, cfg: LoopConfig, traj: Trajectory, storage: str = "mcap") -> str:
    """Write ``traj`` (of ``cfg``) to a new bag at ``path``; return the run id it carries.

    Args:
        path: The bag directory (must not exist).
        cfg: The run's configuration.
        traj: The recorded run (x_k, u_k, θ_k, 1σ and the rate output of every step).
        storage: ``mcap`` or ``sqlite3``.
    """
    run = secrets.token_hex(8)
    codecs = run_codecs(run)
    every = cfg.imu_periods if traj.rate_output is not None else 0
    with BagWriter(path, storage, flushing=False) as bag:
        for t in LOOP_TOPICS:
            bag.add(t.name, t.name if t.name.startswith("/") else f"/{t.name}", t.msgtype, LOOP_DEPTH)  # absolute
        bag.add(PARAMETERS, f"/{PARAMETERS}", PARAMETERS_TYPE, LOOP_DEPTH)
        if every:
            bag.add(IMU, f"/{IMU}", IMU_TYPE, LOOP_DEPTH)
        for group in GROUPS:
            own = {s.name: cfg.values[s.name] for s in SCHEMA.for_group(group)}
            bag.write(PARAMETERS, 0, encode_string(run_parameters_text(f"{WRITER}/{group}", own, group, run)))
        imu = ImuCodec(as_str(cfg.values["imu.frame_id"]))
        omega0, stated = cfg.physical.omega0, as_float(cfg.values["imu.rate_variance"])
        est, sd, output = traj.estimates, traj.estimate_stddev, traj.rate_output
        sampled = ESTIMATORS[cfg.estimator_method].sampled_output
        averager = RateAverager(every) if every and not sampled else None
        for k in range(len(traj.time)):
            stamp = k * cfg.dt_ns
            bag.write(CLOCK, stamp, CLOCK_CODEC.encode(stamp))
            bag.write(STATE, stamp, codecs.state.encode(stamp, traj.state[k]))
            if est is not None and sd is not None:
                bag.write(ESTIMATES, stamp, codecs.estimates.encode(stamp, np.concatenate([est[k], sd[k]])))
            bag.write(CONTROL, stamp, codecs.control.encode(stamp, traj.control[k]))
            if every and output is not None:
                mean = averager.add(float(output[k, 0])) if averager is not None else (
                    float(output[k, 0]) if (k + 1) % every == 0 else None)
                if mean is not None:
                    variance = published_variance(float(output[k, 1]), omega0, stated)
                    bag.write(IMU, stamp, imu.encode(stamp, mean * omega0, variance))
    return run


class ImuBag:
    """A bag of the 'imu' stream of a long run, written as the samples come (O(1) memory in the horizon).

    It holds ``/imu`` (the messages the estimator node would publish) and the run's parameters, so an
    Allan tool reading sensor_msgs/Imu from mcap (allan_variance_ros, imu_utils, …) can take it.

    Args:
        path: The bag directory (must not exist).
        cfg: The run's configuration (``imu_periods`` > 0).
        storage: ``mcap`` or ``sqlite3``.
    """

    def __init__(self, path: Path, cfg: LoopConfig, storage: str = "mcap") -> None:
        if cfg.imu_periods < 1:
            raise ValueError("an imu bag needs imu.rate > 0")
        self._cfg = cfg
        self._stated = as_float(cfg.values["imu.rate_variance"])
        self._codec = ImuCodec(as_str(cfg.values["imu.frame_id"]))
        self._bag = ImuStreamBag(path, cfg.values, WRITER, storage, flushing=False)

    def write(self, samples: NDArray[np.float64]) -> None:
        """Append the next rate samples (shape (n, 2): rate and 1σ, non-dimensional) as Imu messages."""
        cfg, omega0 = self._cfg, self._cfg.physical.omega0
        for rate, sd in samples:
            stamp = ((self._bag.written + 1) * cfg.imu_periods - 1) * cfg.dt_ns  # the interval's last state
            variance = published_variance(float(sd), omega0, self._stated)
            self._bag.write(stamp, self._codec.encode(stamp, float(rate) * omega0, variance))

    def close(self) -> None:
        """Finish the bag (its metadata)."""
        self._bag.close()
