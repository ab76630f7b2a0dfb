"""Topics of the loop: names, message types and the codecs of their fixed layouts.

Names are relative, so a namespace moves the whole loop; ``/clock`` is absolute
by ROS convention. Units are non-dimensional (see README, "Topics").
"""

from __future__ import annotations

from dataclasses import dataclass

from gyro_sim.cdr import ClockCodec, JointStateCodec, WrenchStampedCodec
from gyro_sim.model import ESTIMATE_NAMES

STATE = "state"
CONTROL = "control"
ESTIMATES = "estimates"
CLOCK = "/clock"
PARAMETERS = "run_parameters"
PROGRESS = "recorder/progress"
PROGRESS_EVERY = 16
"""Steps between two messages on ``recorder/progress``; a plant's recorder window must be >= this."""

STATE_NAMES = ("x", "y")

STATE_CODEC = JointStateCodec(STATE_NAMES, velocity=True)
"""position = q = [x, y], velocity = q̇ = [ẋ, ẏ]."""
ESTIMATES_CODEC = JointStateCodec(ESTIMATE_NAMES, velocity=False)
"""position = (D̂_xx, D̂_xy, D̂_yy, K̂_xx, K̂_xy, K̂_yy, Ω̂_z)."""
CONTROL_CODEC = WrenchStampedCodec()
"""force.x = u_x, force.y = u_y; the other fields are zero."""
CLOCK_CODEC = ClockCodec()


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
