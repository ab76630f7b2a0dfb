"""Fast CDR codecs for the loop's fixed-layout messages, in numpy and struct.

The loop's messages (sensor_msgs/JointState with fixed names, geometry_msgs/
WrenchStamped, rosgraph_msgs/Clock) always have the same byte layout, so each
codec builds a template once and then only packs or unpacks the stamp and the
doubles: 1-2 µs a message instead of 7-14 µs for rclpy's generic path. Bytes
are little-endian XCDR1 with the 4-byte encapsulation header, exactly what
``rclpy.serialization.serialize_message`` produces (tested).
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Floats = Sequence[float] | NDArray[np.float64]
"""Doubles to pack: a sequence or a 1-D array."""
ENCAPSULATION = b"\x00\x01\x00\x00"
_STAMP = struct.Struct("<iI")
MAX_SLACK = 8
"""Trailing bytes Fast CDR may add past the content (4 per empty double sequence)."""


class CdrError(ValueError):
    """Bytes that do not have the layout a codec expects."""


def stamp_ns(raw: bytes) -> int:
    """The header stamp [ns] of any stamped message (or a Clock).

    It is the first field after the encapsulation: sec (int32) and nanosec (uint32).
    """
    sec: int
    nsec: int
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nsec


def decode_header_doubles(raw: bytes, count: int, msgtype: str) -> tuple[int, tuple[float, ...]]:
    """(stamp [ns], the ``count`` doubles after the header) of a message of ``msgtype`` with any frame id.

    For the messages that are a std_msgs/Header and doubles only (Vector3Stamped, Imu).

    Raises:
        CdrError: if the bytes are not one.
    """
    if len(raw) < 16 or raw[:4] != ENCAPSULATION:
        raise CdrError(f"not a {msgtype}")
    n = int.from_bytes(raw[12:16], "little")
    pos = 16 + n
    pos += -(pos - 4) % 8  # doubles are aligned to 8 after the encapsulation header
    if n < 1 or len(raw) < pos + 8 * count:
        raise CdrError(f"not a {msgtype} (too short)")
    return stamp_ns(raw), struct.unpack_from(f"<{count}d", raw, pos)


def decode_vector3_stamped(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(stamp [ns], (x, y, z)) of a geometry_msgs/msg/Vector3Stamped with any frame id.

    Raises:
        CdrError: if the bytes are not one.
    """
    stamp, (x, y, z) = decode_header_doubles(raw, 3, "geometry_msgs/msg/Vector3Stamped")
    return stamp, (x, y, z)


def frame_prefix(frame_id: str) -> bytes:
    """The bytes of ``header.frame_id`` as CDR puts them right after the stamp (offset 12): length, UTF-8, NUL."""
    data = frame_id.encode() + b"\x00"
    return struct.pack("<I", len(data)) + data


FRAME_OFFSET = 12
"""Where ``header.frame_id`` starts in any message whose first field is a std_msgs/Header."""


def frame_id(raw: bytes) -> str | None:
    """The ``header.frame_id`` of a stamped message (None if the bytes cannot hold one)."""
    if len(raw) < FRAME_OFFSET + 5 or raw[:4] != ENCAPSULATION:
        return None
    n = int.from_bytes(raw[FRAME_OFFSET : FRAME_OFFSET + 4], "little")
    end = FRAME_OFFSET + 4 + n
    if n < 1 or len(raw) < end or raw[end - 1] != 0:
        return None
    try:
        return raw[FRAME_OFFSET + 4 : end - 1].decode()
    except UnicodeDecodeError:
        return None


def encode_header(stamp: int, frame: str) -> bytes:
    """A std_msgs/msg/Header: stamp [ns] and frame id."""
    return ENCAPSULATION + _STAMP.pack(*divmod(stamp, 1_000_000_000)) + frame_prefix(frame)


def decode_string(raw: bytes) -> str:
    """The ``data`` of a std_msgs/msg/String: uint32 length (with the NUL), then UTF-8.

    Raises:
        CdrError: if the bytes are not a String.
    """
    if len(raw) < 9 or raw[:4] != ENCAPSULATION:
        raise CdrError("not a std_msgs/msg/String")
    n = int.from_bytes(raw[4:8], "little")
    if n < 1 or len(raw) < 8 + n:
        raise CdrError("not a std_msgs/msg/String (bad length)")
    try:
        return raw[8 : 8 + n - 1].decode()
    except UnicodeDecodeError:
        raise CdrError("std_msgs/msg/String that is not UTF-8") from None


class _Layout:
    """Byte template of one fixed-layout message: constant bytes, stamp and doubles.

    Fields are appended in order, aligned relative to the end of the
    encapsulation header. Padding bytes are written as zero and never checked:
    Fast CDR leaves them uninitialised. Like Fast CDR, an empty double sequence
    gets no alignment. Fast CDR's buffers end in up to ``MAX_SLACK`` bytes of slack (its
    size estimate aligns empty sequences); we write none, since rosbags'
    deserialiser rejects more than 3, and accept them on decode.
    """

    def __init__(self, frame_id: str | None = "") -> None:
        self.buf = bytearray(ENCAPSULATION)
        self.significant = bytearray(b"\x01" * 4)
        self.regions: list[tuple[int, int]] = []  # (offset, count) of double fields
        if frame_id is not None:
            self._raw(b"\x00" * 8, 0)  # stamp, packed per message
            self.string(frame_id)

    def _raw(self, data: bytes, significant: int = 1) -> None:
        self.buf += data
        self.significant += bytes([significant]) * len(data)

    def align(self, n: int) -> None:
        self._raw(b"\x00" * (-(len(self.buf) - 4) % n), 0)

    def u32(self, v: int) -> None:
        self.align(4)
        self._raw(struct.pack("<I", v))

    def string(self, s: str) -> None:
        data = s.encode() + b"\x00"
        self.u32(len(data))
        self._raw(data)

    def doubles(self, n: int) -> None:
        if n:
            self.align(8)
        self.regions.append((len(self.buf), n))
        self._raw(b"\x00" * (8 * n), 0)

    def sequence(self, n: int) -> None:
        self.u32(n)
        self.doubles(n)


class _FixedCodec:
    """Packs and unpacks a stamp and the double fields of a fixed layout."""

    msgtype = ""

    def __init__(self, layout: _Layout, description: str) -> None:
        self.template = bytes(layout.buf)
        self.size = len(self.template)
        self.description = description
        # Struct: header, stamp, then constant byte runs around the non-empty double fields.
        self.regions = [(offset, count) for offset, count in layout.regions if count]
        if not 1 <= len(self.regions) <= 2:
            raise ValueError("a fixed layout needs one or two non-empty double fields")
        fmt, segments, pos = "<4siI", [], 12
        for offset, count in self.regions:
            segments.append(self.template[pos:offset])
            fmt += f"{offset - pos}s{count}d"
            pos = offset + 8 * count
        segments.append(self.template[pos:])
        fmt += f"{self.size - pos}s"
        self._pack = struct.Struct(fmt).pack
        self._unpack = struct.Struct(fmt).unpack_from
        self._segments = segments
        self.values = sum(c for _, c in self.regions)
        self._split = self.regions[0][1] if len(self.regions) == 2 else None
        first = self.regions[0][1]
        float_fields = list(range(4, 4 + first))
        if self._split is not None:
            float_fields += range(5 + first, 5 + first + self.regions[1][1])
        self._floats = operator.itemgetter(*float_fields)
        # Runs of significant constant bytes after the stamp, checked on decode.
        sig = layout.significant
        self._checks: list[tuple[int, bytes]] = []
        j = 12
        while j < self.size:
            if sig[j]:
                k = j
                while k < self.size and sig[k]:
                    k += 1
                self._checks.append((j, self.template[j:k]))
                j = k
            else:
                j += 1
        self._constant = operator.itemgetter(*(slice(o, o + len(b)) for o, b in self._checks))
        # itemgetter returns a bare value for one key, a tuple for several.
        self._constant_bytes: bytes | tuple[bytes, ...] = tuple(b for _, b in self._checks)
        if len(self._checks) == 1:
            self._constant_bytes = self._checks[0][1]
        self._significant = np.frombuffer(bytes(sig), dtype=bool)
        self._constant_mask = self._significant.copy()
        self._constant_mask[4:12] = False  # the stamp varies
        self.padding = ~self._significant
        """True at the padding bytes, whose content Fast CDR leaves undefined."""

    def _encode(self, stamp_ns: int, values: Floats) -> bytes:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        seg = self._segments
        if self._split is None:
            return self._pack(ENCAPSULATION, sec, nsec, seg[0], *values, seg[1])
        n = self._split
        return self._pack(ENCAPSULATION, sec, nsec, seg[0], *values[:n], seg[1], *values[n:], seg[2])

    def decode(self, raw: bytes) -> tuple[int, tuple[float, ...]]:
        """Return (stamp_ns, all double fields in order).

        Raises:
            CdrError: if ``raw`` does not have this codec's layout.
        """
        if (not 0 <= len(raw) - self.size <= MAX_SLACK or raw[:4] != ENCAPSULATION
                or self._constant(raw) != self._constant_bytes):
            raise CdrError(f"not a {self.msgtype} {self.description}")
        fields = self._unpack(raw)
        return fields[1] * 1_000_000_000 + fields[2], self._floats(fields)

    def decode_many(self, raws: Sequence[bytes]) -> tuple[NDArray[np.int64], Array]:
        """Decode a batch at once: (stamps [ns], values of shape (n, values))."""
        n = len(raws)
        blob = b"".join(raws)
        if len(blob) != n * self.size:  # Fast CDR's trailing slack: trim it per message
            if not all(0 <= len(r) - self.size <= MAX_SLACK for r in raws):
                raise CdrError(f"batch is not made of {self.msgtype} messages of {self.size} bytes")
            blob = b"".join(r[: self.size] for r in raws)
        rows = np.frombuffer(blob, dtype=np.uint8).reshape(n, self.size)
        template = np.frombuffer(self.template, dtype=np.uint8)
        mask = self._constant_mask
        if n and not (rows[:, mask] == template[mask]).all():
            raise CdrError(f"batch has messages that are not {self.msgtype} {self.description}")
        stamp = rows[:, 4:12].copy().view(np.dtype([("sec", "<i4"), ("nsec", "<u4")])).reshape(n)
        stamps = stamp["sec"].astype(np.int64) * 1_000_000_000 + stamp["nsec"]
        cols = [rows[:, o : o + 8 * c].copy().view("<f8").reshape(n, c) for o, c in self.regions]
        return stamps, np.hstack(cols)


class JointStateCodec(_FixedCodec):
    """sensor_msgs/msg/JointState with fixed names, one position per name.

    Args:
        names: Joint names (the ``name`` field).
        velocity: True if ``velocity`` has one entry per name, False if empty.
        frame_id: Header frame id.
    """

    msgtype = "sensor_msgs/msg/JointState"

    def __init__(self, names: Sequence[str], velocity: bool = True, frame_id: str = "") -> None:
        n = len(names)
        layout = _Layout(frame_id)
        layout.u32(n)
        for name in names:
            layout.string(name)
        layout.sequence(n)
        layout.sequence(n if velocity else 0)
        layout.sequence(0)  # effort
        self.names = tuple(names)
        super().__init__(layout, f"with names {list(names)}, {n} positions and {n if velocity else 0} velocities")

    def encode(self, stamp_ns: int, values: Floats) -> bytes:
        """Serialize positions then velocities, given as one flat sequence."""
        return self._encode(stamp_ns, values)


class WrenchStampedCodec(_FixedCodec):
    """geometry_msgs/msg/WrenchStamped; decode returns (fx, fy, fz, tx, ty, tz)."""

    msgtype = "geometry_msgs/msg/WrenchStamped"

    def __init__(self, frame_id: str = "") -> None:
        layout = _Layout(frame_id)
        layout.doubles(6)
        super().__init__(layout, f"with frame id {frame_id!r}")

    def encode(self, stamp_ns: int, force: Floats, torque: Floats = (0.0, 0.0, 0.0)) -> bytes:
        """Serialize force [x, y] (z = 0) or [x, y, z] and torque."""
        fz = force[2] if len(force) > 2 else 0.0
        return self._encode(stamp_ns, (force[0], force[1], fz, *torque))


class Vector3StampedCodec(_FixedCodec):
    """geometry_msgs/msg/Vector3Stamped; decode returns (x, y, z)."""

    msgtype = "geometry_msgs/msg/Vector3Stamped"

    def __init__(self, frame_id: str = "") -> None:
        layout = _Layout(frame_id)
        layout.doubles(3)
        super().__init__(layout, f"with frame id {frame_id!r}")

    def encode(self, stamp_ns: int, vector: Floats) -> bytes:
        """Serialize the vector (x, y, z)."""
        return self._encode(stamp_ns, vector)


class ImuCodec(_FixedCodec):
    """sensor_msgs/msg/Imu of a z-axis rate gyroscope, REP 145.

    angular_velocity = (0, 0, Ω̂_z) [rad/s] with variance ``variance`` on z (always stated, > 0)
    and ``UNMEASURED`` on x and y (this gyroscope does not sense them, but it does estimate an
    angular velocity); orientation and linear acceleration, which it does not estimate at all, are
    marked unavailable as REP 145 and Imu.msg ask: element 0 of their covariance −1 (the identity
    quaternion, a zero acceleration). Decode returns the 37 doubles.
    """

    msgtype = "sensor_msgs/msg/Imu"
    UNMEASURED = 1e6
    """Variance [(rad/s)²] reported for the x and y rates, which a z-axis gyroscope does not measure."""

    def __init__(self, frame_id: str) -> None:
        layout = _Layout(frame_id)
        layout.doubles(37)  # orientation 4, its covariance 9, angular velocity 3 + 9, linear acc. 3 + 9
        super().__init__(layout, f"with frame id {frame_id!r}")
        self.frame_id = frame_id

    def encode(self, stamp_ns: int, rate: float, variance: float) -> bytes:
        """Serialize Ω̂_z [rad/s] and its variance [(rad/s)²]."""
        u = self.UNMEASURED
        return self.encode_vector(stamp_ns, (0.0, 0.0, rate), (u, u, variance))

    def encode_vector(self, stamp_ns: int, rates: Floats, variances: Floats) -> bytes:
        """Serialize the angular velocity (x, y, z) [rad/s] and each axis's variance [(rad/s)²].

        The covariance is diagonal (independent axes); an axis the gyro does not sense has rate 0 and
        variance ``UNMEASURED``.
        """
        return self._encode(stamp_ns, (0.0, 0.0, 0.0, 1.0, -1.0, *_ZEROS8,
                                       rates[0], rates[1], rates[2], variances[0], 0.0, 0.0, 0.0, variances[1], 0.0,
                                       0.0, 0.0, variances[2], 0.0, 0.0, 0.0, -1.0, *_ZEROS8))


_ZEROS8 = (0.0,) * 8


class ClockCodec:
    """rosgraph_msgs/msg/Clock."""

    msgtype = "rosgraph_msgs/msg/Clock"
    size = 12

    def encode(self, stamp_ns: int) -> bytes:
        """Serialize a clock message."""
        return ENCAPSULATION + _STAMP.pack(*divmod(stamp_ns, 1_000_000_000))

    def decode(self, raw: bytes) -> int:
        """Return the time in nanoseconds."""
        if len(raw) != self.size or raw[:4] != ENCAPSULATION:
            raise CdrError(f"not a {self.msgtype}")
        return stamp_ns(raw)
