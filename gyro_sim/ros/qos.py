"""The QoS of every loop topic."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gyro_sim.core.parameters import LOOP_DEPTH

STOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
"""Volatile: a stop message must not reach the nodes of a later run."""
LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOOP_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Reliable and transient-local, so a message sent before a late peer matched still
reaches it. Depth 64 covers what can be in flight: one or two messages between
lockstep peers, at most ``lockstep.recorder_window`` (≤ ``RECORDER_WINDOW``, 48) to the recorder.
(Depth 1000 cost ~10 % of the loop's speed.)"""

INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""For 'angular_rate_input': a driver may publish a whole profile ahead of the run (10,000 samples)."""


def reading(qos: QoSProfile) -> QoSProfile:
    """``qos`` for a loop subscription: keep-all, so no burst of other messages can evict the peer's.

    History is not part of QoS matching: writers keep their last ``depth`` for late joiners,
    readers keep what they have not taken yet (up to Fast DDS's resource limit of 5,000 samples,
    beyond which a reliable writer waits and re-sends).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=qos.reliability, durability=qos.durability)
