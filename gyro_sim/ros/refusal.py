"""A loop node refused at start (a bad parameter, a bag path that exists) stops the run it would have joined.

Without it the plant could not tell a recorder that exited at start from one that never came: it would
wait its ``lockstep.recorder_grace`` and run on without a bag (or, for a controller, wait for its
``lockstep.timeout``). The refused process, before it exits 2, listens for the plant's latched
``run_parameters`` for at most ``REFUSAL_WAIT`` and sends that run a stop, as a node that fails does.
"""

from __future__ import annotations

import threading
import time

from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from gyro_sim.ros.cdr import CdrError
from gyro_sim.ros.qos import LOOP_QOS, STOP_QOS, reading
from gyro_sim.ros.topics import PARAMETERS, STOP, document_group, document_run, parse_run_parameters, stop_text

REFUSAL_WAIT = 5.0
"""Wall time [s] a refused node waits for a plant to tell: nodes started together (the README's example) can
take seconds each to come up on a loaded machine; the plant decides on a recorder after its 2 s grace."""
PEER_GROUPS = ("controller", "estimator", "recorder")
"""The groups whose refusal stops the run: the plant's peers (a refused plant has no run to stop)."""


def announce_refusal(node_name: str, why: str, context: Context | None = None,
                     stopped: threading.Event | None = None) -> str | None:
    """Tell the run of the first plant heard within ``REFUSAL_WAIT`` that ``node_name`` was refused.

    Args:
        node_name: The refused node's name (resolved in the process's namespace, as the node would be).
        why: The refusal, one line.
        context: The rclpy context (default: the global one).
        stopped: Set by a signal: stop waiting.

    Returns:
        The run id told, or None if no plant spoke in time.
    """
    node = Node(node_name, context=context, start_parameter_services=False, enable_rosout=False)
    executor = SingleThreadedExecutor(context=context)
    try:
        runs: list[str] = []

        def on_parameters(raw: bytes) -> None:
            try:
                doc = parse_run_parameters(raw)
            except CdrError:
                return
            if document_group(doc) == "plant" and not runs:
                runs.append(document_run(doc))

        node.create_subscription(String, PARAMETERS, on_parameters, reading(LOOP_QOS), raw=True)
        stop = node.create_publisher(String, STOP, STOP_QOS)
        executor.add_node(node)
        deadline = time.monotonic() + REFUSAL_WAIT
        while not (runs and stop.get_subscription_count()) and time.monotonic() < deadline and not (
                stopped is not None and stopped.is_set()):
            executor.spin_once(timeout_sec=0.05)
        if not runs:
            return None
        stop.publish(String(data=stop_text(node.get_fully_qualified_name(), runs[0], f"refused at start: {why}")))
        stop.wait_for_all_acked(Duration(seconds=1.0))
        return runs[0]
    finally:
        executor.shutdown()
        node.destroy_node()
