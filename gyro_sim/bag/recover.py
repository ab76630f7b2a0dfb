"""Recovering a bag whose recorder did not finish (SIGKILL, a full disk), like ``ros2 bag reindex``.

Without its end a bag has no ``metadata.yaml`` (mcap: no summary or footer either), so no reader
opens it. What the recorder flushed is on disk, though: every complete mcap chunk (the recorder
closes one every ``gyro_sim.bag.writer.FLUSH_PERIOD``), or every committed sqlite3 row. ``recover`` reads those in file
order and writes them into a new, complete bag beside the old one, which is left as it is.
"""

from __future__ import annotations

import shutil
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path

from gyro_sim.bag.paths import has_storage
from gyro_sim.bag.reader import ALTERED_CHUNK, AlteredBag, BagError, check_regular_files
from gyro_sim.bag.writer import BagWriter
from gyro_sim.core.parameters import LOOP_DEPTH


@dataclass
class Recovery:
    """What ``recover`` found.

    Attributes:
        source: The unfinished bag.
        bag: The new, complete bag.
        messages: Messages recovered, per topic.
        unread_bytes: Bytes at the end of the mcap that were not a complete chunk (lost).
    """

    source: Path
    bag: Path
    messages: dict[str, int] = field(default_factory=dict)
    unread_bytes: int = 0

    def describe(self, why: str = "was not finished by its recorder") -> str:
        """One line for the user: the source, ``why`` it was recovered, and what was."""
        total = sum(self.messages.values())
        lost = f"; the last {self.unread_bytes} bytes were an incomplete chunk" if self.unread_bytes else ""
        return (f"{self.source} {why}: recovered {total} messages "
                f"({', '.join(f'{t} {n}' for t, n in self.messages.items())}) into {self.bag}{lost}")


def unfinished(path: str | Path) -> bool:
    """A bag directory without ``metadata.yaml`` that holds an mcap or sqlite3 file."""
    path = Path(path)
    return has_storage(path) and not (path / "metadata.yaml").exists()


def recover(path: str | Path, out: str | Path | None = None) -> Recovery:
    """Write every complete record of the unfinished bag ``path`` into a new bag (default ``PATH.recovered``).

    Raises:
        BagError: if ``path`` holds no readable storage file, or ``out`` exists.
    """
    path = Path(path)
    out = Path(out) if out is not None else path.with_name(path.name + ".recovered")
    if out.exists():
        raise BagError(f"{out} exists: remove it to recover {path} again")
    files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3")) if path.is_dir() else []
    if not files:
        raise BagError(f"{path}: no .mcap or .db3 file to recover")
    check_regular_files(path)
    source = files[0]
    if source.suffix == ".mcap":
        topics, messages, unread = _read_mcap(source)
        storage = "mcap"
    else:
        topics, messages = _read_sqlite3(source)
        unread, storage = 0, "sqlite3"
    result = Recovery(path, out, {name: 0 for name, _ in topics.values()}, unread)
    try:
        with BagWriter(out, storage, flushing=False, checksums=False) as bag:
            for key, (name, msgtype) in topics.items():
                bag.add(str(key), name, msgtype, LOOP_DEPTH)  # the offered QoS is not in the records
            for key, stamp, data in messages:
                bag.write(str(key), stamp, data)
                result.messages[topics[key][0]] += 1
    except OSError:
        shutil.rmtree(out, ignore_errors=True)  # a half-written recovery would block the next attempt
        raise
    return result


MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes an mcap file starts and ends with."""
Record = tuple[int, int, bytes]
"""(topic key, log time [ns], serialized message)."""


def _read_mcap(path: Path) -> tuple[dict[int, tuple[str, str]], list[Record], int]:
    """Channels and messages of every complete record; bytes left over at the truncated end."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import CRCValidationError, StreamReader

    schemas: dict[int, str] = {}
    topics: dict[int, tuple[str, str]] = {}
    messages: list[Record] = []
    size = path.stat().st_size
    read = 0
    with path.open("rb") as f:
        try:
            for record in StreamReader(f, record_size_limit=size + 1, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    topics[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                elif isinstance(record, Message):
                    messages.append((record.channel_id, record.log_time, record.data))
                read = f.tell()
        except CRCValidationError:
            raise AlteredBag(f"{path}: {ALTERED_CHUNK} (the chunk after byte {read})") from None
        except Exception:  # noqa: BLE001 - the truncated end: any parse error stops the reading there
            pass
    if not topics:
        raise BagError(f"{path}: no complete chunk to recover (the recorder wrote none before it stopped)")
    with path.open("rb") as f:  # a whole file ends in the magic after its footer: nothing lost
        f.seek(read)
        rest = f.read(len(MCAP_MAGIC) + 1)
    return topics, messages, 0 if rest == MCAP_MAGIC else size - read


def _read_sqlite3(path: Path) -> tuple[dict[int, tuple[str, str]], list[Record]]:
    """Topics and committed messages of a rosbag2 sqlite3 file."""
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            topics = {int(i): (str(n), str(t)) for i, n, t in db.execute("SELECT id, name, type FROM topics")}
            rows = [(int(t), int(s), bytes(d)) for t, s, d in
                    db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id")]
    except sqlite3.Error as exc:
        raise BagError(f"{path}: cannot read the sqlite3 file: {exc}") from None
    return topics, rows
