"""Topics of the loop: names, message types, the codecs of their fixed layouts.

Names are relative, so a namespace moves the whole loop; ``/clock`` is absolute
by ROS convention. Units are non-dimensional (see README, "Topics"). No rclpy
here: the offline tools decode bags with these codecs.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import yaml

from gyro_sim.core.model import ESTIMATE_NAMES
from gyro_sim.core.parameters import LOOP_TOPIC_NAMES
from gyro_sim.core.yaml_text import AliasRefused, load_yaml
from gyro_sim.ros.cdr import (
    CdrError,
    ClockCodec,
    JointStateCodec,
    Vector3StampedCodec,
    WrenchStampedCodec,
    decode_string,
    frame_prefix,
)

STATE, ESTIMATES, CONTROL, CLOCK = LOOP_TOPIC_NAMES  # the names are the recorder's default topics
MEASURED = "measured_position"
"""sensor_msgs/msg/JointState from the plant behind a pick-off (``readout.*``): position = y_k, the pick-off's
sample of q at t_k [q0] (noise, delays, ADC), no velocity; the Kalman filter's input."""
OBSERVED = "observed_state"
"""sensor_msgs/msg/JointState from the Kalman filter: position = q̂, velocity = q̇̂ after the sample y_k, stamped
t_k: what the law reads behind a pick-off (``state`` is then the truth, for the analysis)."""
PARAMETERS = "run_parameters"
IMU = "imu"
"""sensor_msgs/msg/Imu: Ω̂_z as a ROS rate sensor (every ``imu.decimation`` steps); not part of the lockstep."""
IMU_TYPE = "sensor_msgs/msg/Imu"
RATE_INPUT = "angular_rate_input"
"""geometry_msgs/msg/Vector3Stamped: vector.z = the true rate [rad/s] from its stamp on (``rate.profile: topic``)."""
RATE_INPUT_TYPE = "geometry_msgs/msg/Vector3Stamped"
RATE_APPLIED = "angular_rate_applied"
"""geometry_msgs/msg/Vector3Stamped from the plant (``rate.profile: topic``): vector.z = the input sample [rad/s]
it integrates from the period at the stamp on, sent when the sample in effect changes; frame_id = the run id.
The analysis rebuilds Ω_z(t) from these, never from the input (whose samples may be rejected, late or superseded)."""
PARAMETER_CHANGES = "parameter_changes"
"""std_msgs/String YAML ``{node, step, changes: {name: value}}``: a run-time change, when it took effect."""
STOP = "lockstep/stop"
"""std_msgs/String YAML ``{node, run, why}`` from a node that stops before the end: its run's peers stop too."""
SET_ASIDE = "/set_aside"
"""Suffix of the bag topic that holds the messages of a loop topic that are not the run's own."""
PROGRESS = "recorder/progress"
"""std_msgs/Header: stamp = t_k, the recorder holds every loop message of steps < k; frame_id = the run id."""
PROGRESS_TYPE = "std_msgs/msg/Header"
PROGRESS_EVERY = 16
"""Steps between two messages on ``recorder/progress``; a plant's recorder window must be >= this."""

STATE_NAMES = ("x", "y")

RUN_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")
"""What ``lockstep.run_id`` may be (it goes into header.frame_id)."""


@dataclass(frozen=True)
class RunCodecs:
    """The codecs of one run's messages: their ``header.frame_id`` is the run id.

    Attributes:
        run: The run id ("" in bags recorded before runs had one).
        state: position = q = [x, y], velocity = q̇ = [ẋ, ẏ].
        estimates: position = θ̂ = (D̂_xx, D̂_xy, D̂_yy, K̂_xx, K̂_xy, K̂_yy, Ω̂_z, d̂_x, d̂_y); velocity =
            their 1σ (``NO_STDDEV`` = −1: the estimator gives none).
        legacy_estimates: The layout of bags recorded before d̂ and 1σ were added: the first seven.
        control: force.x = u_x, force.y = u_y; the other fields are zero.
        rate_applied: vector.z = the true rate [rad/s] the plant integrates from the stamp on.
        measured: position = y_k = [x, y], the pick-off's sample (``MEASURED``).
        prefix: The bytes every message of the run has at ``cdr.FRAME_OFFSET``.
    """

    run: str
    state: JointStateCodec
    estimates: JointStateCodec
    legacy_estimates: JointStateCodec
    control: WrenchStampedCodec
    rate_applied: Vector3StampedCodec
    measured: JointStateCodec
    prefix: bytes


@functools.cache
def run_codecs(run: str) -> RunCodecs:
    """The codecs of the run ``run`` (built once per run id)."""
    return RunCodecs(run, JointStateCodec(STATE_NAMES, velocity=True, frame_id=run),
                     JointStateCodec(ESTIMATE_NAMES, velocity=True, frame_id=run),
                     JointStateCodec(ESTIMATE_NAMES[:7], velocity=False, frame_id=run),
                     WrenchStampedCodec(frame_id=run), Vector3StampedCodec(frame_id=run),
                     JointStateCodec(STATE_NAMES, velocity=False, frame_id=run), frame_prefix(run))


STATE_CODEC = run_codecs("").state
"""The state codec of a run without id (older bags; tests that build messages by hand)."""
ESTIMATES_CODEC = run_codecs("").estimates
CONTROL_CODEC = run_codecs("").control
LEGACY_ESTIMATES_CODEC = run_codecs("").legacy_estimates
CLOCK_CODEC = ClockCodec()
PARAMETERS_TYPE = "std_msgs/msg/String"


@dataclass(frozen=True)
class TopicInfo:
    """A loop topic as a bag stores it."""

    name: str
    msgtype: str


LOOP_TOPICS: tuple[TopicInfo, ...] = (
    TopicInfo(STATE, STATE_CODEC.msgtype),
    TopicInfo(ESTIMATES, ESTIMATES_CODEC.msgtype),
    TopicInfo(CONTROL, CONTROL_CODEC.msgtype),
    TopicInfo(CLOCK, CLOCK_CODEC.msgtype),
)
"""The topics of one step, in the order of ``LOOP_TOPIC_NAMES``."""
PICKOFF_TOPICS: tuple[TopicInfo, ...] = (TopicInfo(MEASURED, STATE_CODEC.msgtype),
                                         TopicInfo(OBSERVED, STATE_CODEC.msgtype))
"""The topics of one step behind a pick-off, besides ``LOOP_TOPICS`` (what the loop saw: y_k, then q̂, q̇̂)."""
LOOP_TYPES: dict[str, str] = {t.name: t.msgtype for t in LOOP_TOPICS}


def run_parameters_text(node: str, parameters: Mapping[str, object], group: str = "", run: str = "") -> str:
    """The YAML of one ``run_parameters`` message: {node: name, group, run: id, parameters: {…}}."""
    return yaml.safe_dump({"node": node, "group": group, "run": run, "parameters": dict(parameters)},
                          sort_keys=False)


def parameter_change_text(node: str, step: int, changes: dict[str, Any], run: str = "") -> str:
    """The ``parameter_changes`` document of changes that took effect at ``step``."""
    return yaml.safe_dump({"node": node, "run": run, "step": step, "changes": changes}, sort_keys=False)


def stop_text(node: str, run: str, why: str) -> str:
    """The ``lockstep/stop`` document of a node of run ``run`` that stops before the end."""
    return yaml.safe_dump({"node": node, "run": run, "why": why}, sort_keys=False)


def document_group(doc: Mapping[str, Any]) -> str:
    """The group of the node a ``run_parameters`` document is of (older bags: from the node's name)."""
    group = doc.get("group")
    if isinstance(group, str) and group:
        return group
    name = str(doc.get("node", "")).rsplit("/", 1)[-1]
    return name.removesuffix("_node") if name in ("plant_node", "controller_node", "estimator_node",
                                                   "recorder_node") else ""


def document_run(doc: Mapping[str, Any]) -> str:
    """The run a document belongs to ("" for documents recorded before runs had ids)."""
    run = doc.get("run", "")
    return run if isinstance(run, str) else ""


def _document(raw: bytes, topic: str, fields: dict[str, type]) -> dict[str, Any]:
    """A YAML mapping in a String message with ``fields`` of the given types, or a CdrError naming ``topic``."""
    try:
        doc = load_yaml(decode_string(raw))
    except AliasRefused as exc:
        raise CdrError(f"'{topic}' message refused: {exc}") from None
    except yaml.YAMLError as exc:
        raise CdrError(f"'{topic}' message is not YAML: {' '.join(str(exc).split())}") from None
    if not (isinstance(doc, dict) and all(isinstance(doc.get(k), t) for k, t in fields.items())):
        raise CdrError(f"'{topic}' message is not a mapping with " + " and ".join(f"'{k}'" for k in fields))
    return doc


def parse_parameter_change(raw: bytes) -> dict[str, Any]:
    """Decode one ``parameter_changes`` message: {"node": name, "step": k, "changes": {…}}.

    Raises:
        CdrError: if it is not a String holding such a YAML mapping.
    """
    return _document(raw, PARAMETER_CHANGES, {"node": str, "step": int, "changes": dict})


def parse_stop(raw: bytes) -> dict[str, Any]:
    """Decode one ``lockstep/stop`` message: {"node": name, "run": id, "why": text}.

    Raises:
        CdrError: if it is not a String holding such a YAML mapping.
    """
    return _document(raw, STOP, {"node": str, "run": str, "why": str})


def parse_run_parameters(raw: bytes) -> dict[str, Any]:
    """Decode one ``run_parameters`` message: {"node": name, "parameters": {…}}.

    Raises:
        CdrError: if it is not a String holding such a YAML mapping.
    """
    return _document(raw, PARAMETERS, {"node": str, "parameters": dict})
