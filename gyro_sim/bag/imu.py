"""A bag of a gyro's 'imu' stream alone (gyro_node's ``gyro.bag``, gyro_characterize's Allan run).

The bag holds ``/imu`` and the ``run_parameters`` documents of the loop's groups, so its reader knows the
loop (``gyro_sim.tools.imu_report`` reports it). No rclpy.
"""

from __future__ import annotations

import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gyro_sim.bag.connections import encode_string
from gyro_sim.bag.reader import BagError, read_raw, run_documents, vouched_documents, vouched_pairs
from gyro_sim.bag.writer import BagWriter
from gyro_sim.core.parameters import LOOP_DEPTH, ParameterError, Value
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError, ImuCodec, decode_header_doubles
from gyro_sim.ros.topics import IMU, IMU_TYPE, PARAMETERS, PARAMETERS_TYPE, STATE, run_parameters_text

GROUPS = ("plant", "controller", "estimator")
"""The loop's groups whose documents a bag written without the recorder holds."""
AXES = ("x", "y", "z")
RATE_FIELDS = slice(13, 16)
"""angular_velocity among an Imu's 37 doubles (orientation 4, its covariance 9, then these)."""


class ImuStreamBag:
    """A bag being written of an 'imu' stream as it is published: ``/imu`` and the loop's documents.

    Args:
        path: The bag directory (must not exist).
        values: The loop's parameter values (each group's go into its document).
        writer: The name the documents give as their node (``/gyro_node``).
        storage: ``mcap`` or ``sqlite3``.
        flushing: Flush as it goes (``BagWriter``), so that a killed writer leaves what it wrote.
    """

    def __init__(self, path: Path, values: Mapping[str, Value], writer: str, storage: str = "mcap",
                 flushing: bool = True) -> None:
        self._bag = BagWriter(path, storage, flushing=flushing)
        self._bag.add(IMU, f"/{IMU}", IMU_TYPE, LOOP_DEPTH)
        self._bag.add(PARAMETERS, f"/{PARAMETERS}", PARAMETERS_TYPE, LOOP_DEPTH)
        run = secrets.token_hex(8)
        for group in GROUPS:
            own = {s.name: values[s.name] for s in SCHEMA.for_group(group)}
            self._bag.write(PARAMETERS, 0, encode_string(run_parameters_text(f"{writer}/{group}", own, group, run)))
        self.written = 0
        """Messages written."""

    def write(self, stamp_ns: int, raw: bytes) -> None:
        """Append one Imu message (its CDR bytes, as published)."""
        self._bag.write(IMU, stamp_ns, raw)
        self.written += 1

    def close(self) -> None:
        """Finish the bag (its metadata)."""
        self._bag.close()


@dataclass(frozen=True)
class ImuRecord:
    """The 'imu' stream of a bag.

    Attributes:
        cfg: The loop (from the documents).
        stamps_ns: Each message's header stamp, (m,).
        rates: Angular velocity (x, y, z) [rad/s], (3, m).
        variances: Each axis's stated variance [(rad/s)²], (3, m).
        axes: The sensed axes (not 0 with ``ImuCodec.UNMEASURED`` in every message).
    """

    cfg: LoopConfig
    stamps_ns: NDArray[np.int64]
    rates: NDArray[np.float64]
    variances: NDArray[np.float64]
    axes: tuple[str, ...]

    @property
    def sample_rate_hz(self) -> float:
        """Messages per second of the stamps."""
        span = float(self.stamps_ns[-1] - self.stamps_ns[0]) * 1e-9
        return (len(self.stamps_ns) - 1) / span if span > 0 else float("nan")


def imu_only(path: Path) -> bool:
    """Does the bag hold 'imu' and not the loop's 'state' (a bag of the stream alone)?

    Raises:
        BagError: if ``path`` is not a readable bag.
    """
    _, types = read_raw(path, [])
    return IMU in types and STATE not in types


def read_imu(path: Path) -> ImuRecord:
    """The 'imu' stream and the loop of a bag.

    Raises:
        BagError: the bag has no ``imu`` or ``run_parameters``, or they do not decode.
    """
    raw, types = read_raw(path, [IMU, PARAMETERS])
    missing = [t for t in (IMU, PARAMETERS) if not raw.get(t)]
    if missing:
        raise BagError(f"{path}: the bag has no messages on {', '.join(repr(t) for t in missing)} "
                       f"(topics found: {sorted(types) or 'none'})")
    try:
        used = vouched_documents(run_documents(raw[PARAMETERS]))[0]
        cfg = LoopConfig.from_values(SCHEMA.resolve(vouched_pairs(used)))
        decoded = [decode_header_doubles(r, 37, IMU_TYPE) for r in raw[IMU]]
    except (BagError, CdrError) as exc:
        raise BagError(f"{path}: {exc}") from None
    except ParameterError as exc:
        raise BagError(f"{path}: recorded parameters are invalid: {exc}") from None
    stamps = np.array([s for s, _ in decoded], dtype=np.int64)
    doubles = np.array([d for _, d in decoded])
    variances = doubles[:, [16, 20, 24]].T
    rates = np.ascontiguousarray(doubles[:, RATE_FIELDS].T)
    # an axis not sensed is 0 with ImuCodec.UNMEASURED throughout (the gradient law states more: 1.2e7)
    axes = tuple(a for a, r, v in zip(AXES, rates, variances, strict=True)
                 if not (np.all(r == 0.0) and np.all(v == ImuCodec.UNMEASURED)))
    return ImuRecord(cfg, stamps, rates, variances, axes)
