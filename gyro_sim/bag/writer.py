"""A rosbag2 bag being written: connections by topic, periodic flushes a killed recorder's bag recovers from.

Over rosbags' ``Writer`` (pinned in requirements.txt). Two things its public API does not offer, and the
reason this module reaches past it (``test_bag::test_the_bag_writer_flushes_and_finishes_as_rosbag2``
fails first if a rosbags upgrade moves them):

- a flush: rosbags closes an mcap chunk every 1 MiB and commits sqlite3 only at the end, so a recorder
  killed with SIGKILL would lose everything since; ``flush`` closes the open chunk and flushes the file
  (``McapWriter.chunk``, ``close_chunk``, ``bio``) or commits the transaction (``Sqlite3Writer.conn``);
- the distribution: rosbags writes ``ros_distro: rosbags`` where rosbag2 writes the distro; ``close``
  puts ``jazzy`` there, as ``ros2 bag info`` shows for a bag rosbag2 wrote;
- the chunk CRCs: rosbags writes 0 ("not computed") in every mcap chunk's ``uncompressed_crc``; each
  chunk gets its CRC-32, which rosbags' reader, mcap's and ``mcap doctor`` check
  (``with_chunk_crcs``).
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from pathlib import Path

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from gyro_sim.bag.checksums import KEY, Checksums
from gyro_sim.bag.connections import TYPESTORE, offered_qos

FLUSH_PERIOD = 0.25
"""Wall time [s] after which what is written is put on disk: a SIGKILL loses at most this (plus
``FLUSH_CHECK_EVERY`` messages)."""
FLUSH_CHECK_EVERY = 256
"""Writes between two looks at the clock."""
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
CHUNK_CRC_OFFSET = 1 + 8 + 3 * 8
"""Bytes from an mcap chunk record's start to its ``uncompressed_crc``: opcode, length, start and end
time, uncompressed size (the mcap specification; rosbags' reader reads it there too)."""


def with_chunk_crcs(storage: McapWriter) -> Callable[[], None]:
    """``storage.close_chunk`` that also writes the chunk's CRC-32 into the record it wrote."""
    close_chunk = storage.close_chunk

    def close_chunk_with_crc() -> None:
        crc = zlib.crc32(storage.chunk.bio.getbuffer())
        start = storage.bio.tell()
        close_chunk()
        end = storage.bio.tell()
        storage.bio.seek(start + CHUNK_CRC_OFFSET)
        storage.bio.write(crc.to_bytes(4, "little"))
        storage.bio.seek(end)

    return close_chunk_with_crc


class BagWriter:
    """An open bag: ``add`` a topic, ``write`` its CDR bytes at a stamp, ``close`` once.

    Args:
        path: The bag directory to create (it must not exist).
        storage: ``mcap`` or ``sqlite3``.
        flushing: Flush every ``FLUSH_PERIOD`` while messages come (a recorder that may be killed); a
            bag written in one go from data at hand has nothing to recover and skips it.
        checksums: Store the messages' CRC-32 sums in the metadata (``gyro_sim.bag.checksums``); a
            recovery, which cannot vouch for what it read, leaves them out.

    Raises:
        OSError: if the bag cannot be created (``WriterError`` included, as its cause).
    """

    def __init__(self, path: Path, storage: str, flushing: bool = True, checksums: bool = True) -> None:
        self.path = path
        """The bag directory."""
        self._writer: Writer | None = Writer(path, version=9, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
        except WriterError as exc:
            raise OSError(str(exc)) from exc
        if isinstance(self._writer.storage, McapWriter):  # rosbags closes chunks itself too (1 MiB, close)
            self._writer.storage.close_chunk = with_chunk_crcs(self._writer.storage)  # type: ignore[method-assign]
        self._connections: dict[str, Connection] = {}
        self._flushing = flushing
        self.checksums = Checksums() if checksums else None
        """What is written, per topic (None: not kept)."""
        self._written = 0
        self._flush_at = time.monotonic() + FLUSH_PERIOD

    def __enter__(self) -> BagWriter:
        """The bag, closed at the end of the ``with`` block."""
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        """Close the bag, also after an exception (as rosbags' ``Writer`` does).

        After a failed write (a full disk) ``abandon`` it: closing would fail the same way, and its flushed
        chunks stay readable.
        """
        if kind is not None and issubclass(kind, OSError):
            self.abandon()
        else:
            self.close()

    def __contains__(self, topic: str) -> bool:
        """Has ``topic`` a connection in the bag?"""
        return topic in self._connections

    def add(self, topic: str, name: str, msgtype: str, depth: int) -> None:
        """A connection for ``topic`` named ``name`` in the bag (absolute, as rosbag2 names them).

        ``depth``: the keep-last depth of the publishers' QoS, stored as the offered profile.
        """
        if self._writer is None or topic in self._connections:
            return
        self._connections[topic] = self._writer.add_connection(name, msgtype, typestore=TYPESTORE,
                                                               offered_qos_profiles=[offered_qos(depth)])

    def write(self, topic: str, stamp: int, raw: bytes) -> None:
        """Write one message of ``topic`` (added before) at ``stamp`` [ns]; nothing once closed.

        Raises:
            OSError: the disk is full or gone (the bag so far stays readable: ``gyro_sim.bag.recover``).
        """
        if self._writer is None:
            return
        connection = self._connections[topic]
        self._writer.write(connection, stamp, raw)
        if self.checksums is not None:
            self.checksums.add(connection.topic, stamp, raw)
        self._written += 1
        if self._flushing and self._written % FLUSH_CHECK_EVERY == 0 and time.monotonic() >= self._flush_at:
            self.flush()

    def flush(self) -> None:
        """Put what is written so far on disk, readable without the bag's end (module docstring)."""
        self._flush_at = time.monotonic() + FLUSH_PERIOD
        storage = self._writer.storage if self._writer is not None else None
        if isinstance(storage, McapWriter):
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
        elif isinstance(storage, Sqlite3Writer):
            storage.conn.commit()

    def close(self) -> None:
        """Finish the bag, its metadata as rosbag2 writes it; safe to call twice.

        Raises:
            OSError: the bag cannot be finished.
        """
        writer, self._writer = self._writer, None
        if writer is None:
            return
        if self.checksums is not None:
            writer.set_custom_data(KEY, self.checksums.text())
        writer.close()
        meta = self.path / "metadata.yaml"
        meta.write_text(meta.read_text().replace("ros_distro: rosbags", "ros_distro: jazzy"))

    def abandon(self) -> None:
        """Close after a failed write, ignoring what fails now (the bag is recovered from its flushes)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except (OSError, WriterError):
                pass
