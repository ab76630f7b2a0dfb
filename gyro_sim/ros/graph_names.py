"""Who publishes and who subscribes a topic, by node name, as the ROS graph lists them now."""

from __future__ import annotations

import time

from rclpy.node import Node

UNNAMED = "_UNKNOWN_"
"""Part of the name the graph gives a matched writer whose node it does not know yet (~0.1 s after matching)."""


def publisher_nodes(node: Node, topic: str) -> list[str]:
    """Fully qualified names of the nodes publishing ``topic`` (relative to ``node``) now."""
    return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                  for i in node.get_publishers_info_by_topic(node.resolve_topic_name(topic)))


def subscriber_nodes(node: Node, topic: str) -> list[str]:
    """Fully qualified names of the nodes subscribed to ``topic`` (relative to ``node``) now."""
    return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                  for i in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic)))


def named_publishers(node: Node, topic: str, at_least: int = 1, wait: float = 3.0) -> list[str]:
    """The publishers of ``topic`` once the graph names them, for an error line.

    A writer is matched ~0.1 s before its node's name is known: this waits at most ``wait`` s of wall
    time for ``at_least`` named publishers, and returns what the graph lists then.
    """
    deadline = time.monotonic() + wait
    names = publisher_nodes(node, topic)
    while (len(names) < at_least or any(UNNAMED in n for n in names)) and time.monotonic() < deadline:
        time.sleep(0.02)
        names = publisher_nodes(node, topic)
    return names
