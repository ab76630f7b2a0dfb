"""Reading a recorded run back from its bag (no rclpy).

Reads a rosbag2 bag (mcap or sqlite3) with rosbags, decodes the loop's
fixed-layout messages in batches and rebuilds the run's configuration from the
``run_parameters`` the nodes published.
"""

from __future__ import annotations

import stat
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from gyro_sim.bag.checksums import Checksums, integrity
from gyro_sim.bag.trajectory import SeenByTheLoop, seen_from_raw, trajectory_from_raw
from gyro_sim.core.parameters import LOOP_GROUPS, ParameterError
from gyro_sim.core.rate_profile import RateProfile, first_period
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.cdr import CdrError, decode_vector3_stamped
from gyro_sim.ros.topics import (
    CLOCK,
    CONTROL,
    ESTIMATES,
    PARAMETER_CHANGES,
    PARAMETERS,
    RATE_APPLIED,
    RATE_INPUT,
    SET_ASIDE,
    STATE,
    STOP,
    document_group,
    parse_parameter_change,
    parse_run_parameters,
    parse_stop,
)


class BagError(RuntimeError):
    """A path that is not a readable bag of a gyro_loop run; the message says why."""


class UnreadableBag(BagError):
    """A bag whose metadata or storage file rosbags cannot read (garbage metadata.yaml, a truncated mcap)."""


class AlteredBag(BagError):
    """A bag whose bytes are not those written: an mcap chunk that fails its CRC-32."""


CHUNK_CRC_MISMATCH = "Chunk checksum mismatch."
"""rosbags' ReaderError for an mcap chunk whose CRC-32 is not that of its bytes."""
ALTERED_CHUNK = "ALTERED: an mcap chunk's bytes fail the CRC-32 its recorder wrote"


@dataclass(frozen=True)
class RecordedRun:
    """A run as read back from its bag.

    Attributes:
        path: The bag directory.
        cfg: Configuration rebuilt from the recorded parameters.
        trajectory: The recorded trajectory (the steps present on every topic).
        parameters: {node: {parameter: value}} as the loop's nodes published them (``vouched_documents``:
            the first document of each group; a forged second one under a node's name is not read).
        counts: Messages per topic.
        complete: True if the bag holds every step of the configured horizon.
        changes: Run-time parameter changes, ``{node, step, changes}`` in step order (empty if none).
        stops: Why the run stopped early, ``{node, run, why}`` per node that said so (empty if it did not).
        verified: True if the messages match the checksums the bag carries, False if they do not (altered),
            None if it carries none; ``integrity`` says which in words.
    """

    path: Path
    cfg: LoopConfig
    trajectory: Trajectory
    parameters: dict[str, dict[str, Any]]
    counts: dict[str, int]
    complete: bool
    changes: list[dict[str, Any]] = field(default_factory=list)
    stops: list[dict[str, Any]] = field(default_factory=list)
    verified: bool | None = None
    integrity: str = "unverified"
    unused_documents: list[str] = field(default_factory=list)
    """run_parameters documents that are not the loop nodes' own, each ``node (why)`` (``vouched_documents``)."""
    group_parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    """{group: parameters} of the loop nodes' documents: what a parameter file to run the loop again holds."""
    seen: SeenByTheLoop | None = None
    """Behind a pick-off, what the loop saw (``measured_position``, ``observed_state``); the trajectory is the truth."""

    @property
    def set_aside(self) -> dict[str, int]:
        """Per loop topic, messages the recorder filed apart (received while the topic had two publishers)."""
        return {t[: -len(SET_ASIDE)]: n for t, n in self.counts.items() if t.endswith(SET_ASIDE)}


@contextmanager
def open_bag(path: str | Path) -> Iterator[AnyReader]:
    """Open a bag with rosbags' AnyReader; any read error becomes one BagError naming the bag.

    BagError and ParameterError raised by the caller's block pass through unchanged.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    check_regular_files(path)
    try:
        with AnyReader([path]) as reader:
            yield reader
    except (BagError, ParameterError):
        raise
    except (AnyReaderError, ReaderError, OSError, ValueError, KeyError) as exc:
        if isinstance(exc, ReaderError) and str(exc) == CHUNK_CRC_MISMATCH:
            raise AlteredBag(f"{path}: {ALTERED_CHUNK}") from None
        raise UnreadableBag(f"{path}: cannot read the bag: {' '.join(str(exc).split())}") from None
    except Exception as exc:  # rosbags' storage readers raise assorted errors on corrupt files
        raise UnreadableBag(f"{path}: the bag is corrupt or truncated: {type(exc).__name__}: "
                            f"{' '.join(str(exc).split())}") from None


def check_regular_files(path: Path) -> None:
    """A bag's metadata.yaml and storage files must be regular files: a FIFO there would block the reader.

    Raises:
        BagError: naming the first that is not.
    """
    for p in sorted(path.iterdir()):
        if (p.name == "metadata.yaml" or p.suffix in (".mcap", ".db3")) and not stat.S_ISREG(p.stat().st_mode):
            raise BagError(f"{path}: {p.name} is not a regular file")


def bag_namespace(topics: Iterable[str]) -> str:
    """The namespace a bag's loop was recorded in: ``/`` or ``/ns/``; ``""`` for a bag of relative names.

    The recorder writes absolute, resolved names as rosbag2 does (``/state``, ``/ns/state``); bags
    recorded before kept the relative ones (``state``).
    """
    names = list(topics)
    for anchor in (STATE, PARAMETERS):  # a bag of the 'imu' stream alone has run_parameters beside it
        for topic in names:
            if topic == anchor:
                return ""
            if topic.endswith("/" + anchor):
                return topic[: -len(anchor)]
    return ""  # not a bag of the loop: names as they are


def loop_name(topic: str, namespace: str) -> str:
    """A bag's topic as the loop names it (relative; ``/clock``, or its remap into the namespace, absolute)."""
    if topic == CLOCK or not namespace or not topic.startswith(namespace):
        return topic
    name = topic[len(namespace):]
    clock = CLOCK.lstrip("/")
    return "/" + name if name == clock or name.startswith(clock + "/") else name  # and /clock/set_aside


def read_raw(path: str | Path, topics: Iterable[str] | None = None,
             checksums: Checksums | None = None) -> tuple[dict[str, list[bytes]], dict[str, str]]:
    """Return ({topic: raw CDR messages in bag order}, {topic: msgtype of every topic in the bag}).

    Topics are named as the loop names them (``state``, ``/clock``), whatever namespace the bag
    was recorded in (``bag_namespace``).

    Args:
        path: The bag directory.
        topics: Read only these topics (default: all).
        checksums: Count every message read into these (``gyro_sim.bag.checksums``).

    Raises:
        BagError: if ``path`` is not a readable rosbag2 bag.
    """
    raw: dict[str, list[bytes]] = {}
    wanted_names = None if topics is None else set(topics)
    with open_bag(path) as reader:
        ns = bag_namespace(c.topic for c in reader.connections)
        names = {c.id: loop_name(c.topic, ns) for c in reader.connections}
        types = {names[c.id]: c.msgtype for c in reader.connections}
        wanted = [c for c in reader.connections if wanted_names is None or names[c.id] in wanted_names]
        lists = {c.id: raw.setdefault(names[c.id], []) for c in wanted}
        if wanted:
            for conn, stamp, data in reader.messages(connections=wanted):
                data = data if data.__class__ is bytes else bytes(data)
                lists[conn.id].append(data)
                if checksums is not None:
                    checksums.add(conn.topic, stamp, data)
    return raw, types


def read_parameters(path: str | Path) -> dict[str, dict[str, Any]]:
    """{group: parameters} the loop's nodes recorded in a bag (``recorded_parameters``), from ``run_parameters``.

    Raises:
        BagError: if the bag is unreadable or has no ``run_parameters``.
    """
    raw, _ = read_raw(path, [PARAMETERS])
    if not raw.get(PARAMETERS):
        raise BagError(f"{path}: the bag has no '{PARAMETERS}'")
    try:
        return recorded_parameters(raw[PARAMETERS])
    except BagError as exc:
        raise BagError(f"{path}: {exc}") from None


def run_documents(raw: list[bytes]) -> list[dict[str, Any]]:
    """The ``run_parameters`` documents of a bag, in bag order.

    Raises:
        BagError: if a message is not a run_parameters document.
    """
    try:
        return [parse_run_parameters(r) for r in raw]
    except CdrError as exc:
        raise BagError(str(exc)) from None


def recorded_parameters(raw: list[bytes]) -> dict[str, dict[str, Any]]:
    """{group: parameters} of the documents the run's own nodes vouch for (``vouched_documents``)."""
    return {document_group(doc): doc["parameters"] for doc in vouched_documents(run_documents(raw))[0]}


def vouched_documents(docs: Iterable[Mapping[str, Any]]) -> tuple[list[Mapping[str, Any]], list[str]]:
    """The loop nodes' documents (the first of each group of ``LOOP_GROUPS``) and the others, ``node (why)``.

    Any other document (a player's, a stranger's with the run's id, a second one of a group, perhaps
    under the same node name) is listed, never used: a document of group 'player' that said
    physical.omega_z = 99 made the analysis report that rate.
    """
    used: dict[str, Mapping[str, Any]] = {}
    unused: list[str] = []
    for doc in docs:
        group = document_group(doc)
        if group not in LOOP_GROUPS:
            unused.append(f"{doc['node']} (group '{group or 'none'}': not a node of the loop)")
        elif group in used:
            unused.append(f"{doc['node']} (a second document of group '{group}'; {used[group]['node']}'s is used)")
        else:
            used[group] = doc
    return [used[g] for g in LOOP_GROUPS if g in used], unused


def vouched_pairs(used: Iterable[Mapping[str, Any]]) -> list[tuple[str, Any]]:
    """The (name, value) pairs of the loop nodes' documents ``used`` (``vouched_documents``).

    A loop node's document gives its group's parameters; the shared ones are the plant's.
    """
    by_group = {document_group(doc): doc for doc in used}
    pairs: list[tuple[str, Any]] = []
    for group in reversed(LOOP_GROUPS):  # the plant's shared values last: its are the run's
        own = by_group.get(group)
        if own is not None:
            pairs += [(n, v) for n, v in own["parameters"].items()
                      if n in SCHEMA.specs and SCHEMA.specs[n].group in (group, "shared")]
    return pairs


def recorded_rate(cfg: LoopConfig, raw: list[bytes], topic: str = RATE_APPLIED) -> RateProfile:
    """The 'topic' rate profile of a run from the samples its plant applied (``RATE_APPLIED``).

    Bags recorded before the plant sent them hold only the input (``RATE_INPUT``): read as stamped.

    Raises:
        BagError: if a recorded sample is not a Vector3Stamped.
    """
    first, rates = [], []
    for r in raw:
        try:
            stamp, (_, _, rate) = decode_vector3_stamped(r)
        except CdrError as exc:
            raise BagError(f"'{topic}': {exc}") from None
        first.append(first_period(stamp, cfg.dt_ns))
        rates.append(rate / cfg.physical.omega0)
    return replace(cfg.rate, samples=(np.array(first, dtype=np.int64), np.array(rates)))


def load_run(path: str | Path) -> RecordedRun:
    """Read a bag of a gyro_loop run.

    Raises:
        BagError: naming what is missing or unreadable.
    """
    path = Path(path)
    read = Checksums()
    raw, types = read_raw(path, checksums=read)
    verified, said = integrity(path, read)
    try:
        stops = [parse_stop(r) for r in raw.get(STOP, [])]
    except CdrError as exc:
        raise BagError(f"{path}: {exc}") from None
    missing = [t for t in (PARAMETERS, STATE, CONTROL) if not raw.get(t)]
    if missing:
        stopped = "".join(f"; the run was stopped by {d['node']}: {d['why']}" for d in stops)
        raise BagError(f"{path}: the bag has no messages on {', '.join(repr(t) for t in missing)} "
                       f"(topics found: {sorted(types) or 'none'}){stopped}")
    try:
        used, unused = vouched_documents(run_documents(raw[PARAMETERS]))
        cfg = LoopConfig.from_values(SCHEMA.resolve(vouched_pairs(used)))
    except BagError as exc:
        raise BagError(f"{path}: {exc}") from None
    except ParameterError as exc:
        raise BagError(f"{path}: recorded parameters are invalid: {exc}") from None
    if cfg.rate.kind == "topic":
        topic = RATE_APPLIED if RATE_APPLIED in types else RATE_INPUT
        cfg = replace(cfg, rate=recorded_rate(cfg, raw.get(topic, []), topic))
    if cfg.law.adaptive and not raw.get(ESTIMATES):
        raise BagError(f"{path}: law '{cfg.law.name}' is adaptive but the bag has no '{ESTIMATES}'")
    try:
        traj = trajectory_from_raw(raw, cfg, complete=False)
        seen = seen_from_raw(raw, traj, cfg)
    except ValueError as exc:
        raise BagError(f"{path}: {exc}") from None
    counts = {t: len(v) for t, v in raw.items()}
    try:
        changes = sorted((parse_parameter_change(r) for r in raw.get(PARAMETER_CHANGES, [])), key=lambda c: c["step"])
    except CdrError as exc:
        raise BagError(f"{path}: {exc}") from None
    return RecordedRun(path, cfg, traj, {doc["node"]: doc["parameters"] for doc in used}, counts,
                       len(traj.time) == cfg.steps, changes, stops, verified, said, unused,
                       {document_group(doc): doc["parameters"] for doc in used}, seen)


