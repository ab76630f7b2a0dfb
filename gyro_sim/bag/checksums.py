"""Checksums a bag carries of its own messages, so that a reader can tell a bag that was altered.

The writer sums a CRC-32 of each message (its stamp and its bytes) per topic and stores the sums
and counts in the bag's ``metadata.yaml`` (``custom_data``, rosbag2's own place for them). The sum
does not depend on the order the messages are read back in. CRC-32 finds every flipped bit and
every burst up to 32 bits in a message, a lost or added one by the count; it is a check against
damage, not a seal: whoever rewrites the messages can rewrite the sums.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gyro_sim.core.yaml_text import load_yaml

KEY = "gyro_loop.checksums"
"""The ``custom_data`` key of the checksums in a bag's metadata."""
ALGORITHM = "crc32-sum/1"
"""What the sums are: per topic, the count and Σ CRC-32(stamp as 8 bytes little-endian + data) mod 2⁶⁴."""
_MASK = (1 << 64) - 1


class Checksums:
    """The running per-topic count and CRC sum of messages, keyed by the bag's (absolute) topic name."""

    def __init__(self) -> None:
        self.topics: dict[str, list[int]] = {}
        """{topic: [messages, Σ CRC-32 mod 2⁶⁴]}."""

    def add(self, topic: str, stamp: int, raw: bytes) -> None:
        """Count one message of ``topic`` at ``stamp`` [ns]."""
        entry = self.topics.get(topic)
        if entry is None:
            entry = self.topics[topic] = [0, 0]
        entry[0] += 1
        entry[1] = (entry[1] + zlib.crc32(raw, zlib.crc32(stamp.to_bytes(8, "little")))) & _MASK

    def text(self) -> str:
        """The checksums as the one-line JSON stored in the metadata."""
        return json.dumps({"algorithm": ALGORITHM, "topics": self.topics}, sort_keys=True)

    def messages(self) -> int:
        """Messages counted, over every topic."""
        return sum(n for n, _ in self.topics.values())


def stored_checksums(bag: Path) -> Mapping[str, Any] | None:
    """The checksums in ``bag``'s metadata.yaml (None if it has none: an older or a recovered bag)."""
    try:
        info = load_yaml((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        text = (info.get("custom_data") or {}).get(KEY)
        doc = json.loads(text) if isinstance(text, str) else None
    except (OSError, KeyError, TypeError, AttributeError, ValueError):
        return None
    return doc if isinstance(doc, Mapping) else None


def integrity(bag: Path, read: Checksums) -> tuple[bool | None, str]:
    """Compare what was read from ``bag`` with the checksums it carries.

    Returns:
        (True, "verified: …") if every topic's count and sum agree; (False, "ALTERED: …") naming the
        first topic that does not; (None, "unverified: …") if the bag carries none.
    """
    stored = stored_checksums(bag)
    if stored is None:
        return None, "unverified: the bag carries no checksums (recorded by an older gyro_loop, or recovered)"
    if stored.get("algorithm") != ALGORITHM or not isinstance(stored.get("topics"), Mapping):
        return None, f"unverified: checksums of an unknown kind ({str(stored.get('algorithm'))[:40]!r})"
    topics: Mapping[str, Any] = stored["topics"]
    for topic in sorted(set(topics) | set(read.topics)):
        want, got = topics.get(topic), read.topics.get(topic, [0, 0])
        if want == got:
            continue
        if want is None:
            what = "is not in its checksums"
        elif isinstance(want, list) and want[:1] != got[:1]:
            what = f"holds {got[0]} messages, {want[0]} were written"
        else:
            what = "holds messages that differ from those written"
        return False, f"ALTERED: topic '{topic}' {what} (CRC-32 sums in metadata.yaml, {KEY})"
    return True, f"verified: {read.messages()} messages on {len(read.topics)} topics match their CRC-32 sums"
