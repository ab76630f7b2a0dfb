"""The process around a node: exit status, executor, spinning, teardown and the Jazzy ``main()``."""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import rclpy
import yaml
from rclpy._rclpy_pybind11 import RCLInvalidROSArgsError
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args, try_shutdown

from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import ParameterError
from gyro_sim.core.yaml_text import load_yaml
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.ros.exit_deadline import arm_exit_deadline
from gyro_sim.ros.refusal import PEER_GROUPS, announce_refusal
from gyro_sim.ros.shm import reclaim_stale_segments
from gyro_sim.ros.topics import LOOP_TOPICS, PICKOFF_TOPICS

EXECUTORS = ("events", "single")
TEARDOWN_LIMIT_S = 5.0
"""A node process that has not exited this long after its run ended exits with its code (stack on stderr)."""


class ProcessNode(Node):
    """A node that ends by itself: ``finished`` holds its exit code once its part of the run is over.

    Subclasses set ``node_name`` and call ``finish`` at the end or ``fail`` on an error.
    """

    node_name: ClassVar[str] = ""

    def __init__(self, process_args: Sequence[str] = (), **kwargs: Any) -> None:
        """Create the node named ``node_name``; ``kwargs`` go to ``rclpy.node.Node``.

        ``process_args``: the command line of the process the node runs in (``main_for``'s), if any.
        """
        super().__init__(self.node_name, **kwargs)
        self.finished = Future()
        self.arguments: list[str] = [*process_args, *(kwargs.get("cli_args") or [])]
        """The ROS arguments the node was given: its process's command line, then its own ``cli_args``."""

    @property
    def logger(self) -> RcutilsLogger:
        """This node's logger (``Node.get_logger``, which rclpy leaves unannotated)."""
        logger: RcutilsLogger = Node.get_logger(self)
        return logger

    def finish(self) -> None:
        """End this node's part of the run with exit code 0."""
        if not self.finished.done():
            self.finished.set_result(ExitCode.OK)

    def fail(self, message: str, code: ExitCode = ExitCode.FAILURE, cause: bool = True) -> None:
        """Log ``message`` once and end the run with a non-zero exit code (``failure`` keeps the message).

        ``cause`` False: the node fails because of another (a timeout waiting for a peer, a peer's
        stop), so it does not announce its stop; the node at the cause does, and a timed-out peer's
        own diagnosis (which node is dead) is kept.
        """
        if not self.finished.done():
            self.logger.error(message)
            self.failure = message
            self.failure_is_cause = cause
            self.finished.set_result(code)

    def interrupt(self) -> None:
        """End the run at a requested stop (a signal), between steps, without an error line."""
        if not self.finished.done():
            self.failure = "stopped by a signal"
            self.finished.set_result(ExitCode.INTERRUPTED)

    failure: str | None = None
    """Why the node failed, if it did."""
    failure_is_cause = False
    """True if the node failed of itself (a full disk, a divergence, an intruder), not because of a peer."""
    passed_on: str | None = None
    """A peer's stop this node tells the rest of its run after it stopped for it (the plant's), if any."""

    def close_outputs(self) -> None:
        """Finish what the node writes (the recorder's bag) before the teardown, which can hang."""

    def unapplied_overrides(self, args: Sequence[str]) -> list[str]:
        """Warnings for command-line ``-p`` values that a params file overrode (none by default)."""
        return []

    def announce_stop(self, why: str) -> None:
        """Tell the peers that this node stops before the end (a loop node publishes it)."""

    def startup_line(self) -> str:
        """What the node is and waits for, logged once when it runs in its own process ("" = nothing)."""
        return ""

    def summary_line(self) -> str:
        """What the node did, logged at a clean end in its own process ("" = nothing)."""
        return ""

    def exit_code(self) -> int:
        """The exit code, or -1 while the node has not finished."""
        return int(self.finished.result()) if self.finished.done() else -1


def raw_publisher(publisher: Publisher) -> Callable[[bytes], None]:
    """Return a function that publishes serialized bytes on ``publisher``.

    It calls the rclpy C++ publisher directly (``Publisher.handle``), skipping
    ``Publisher.publish``'s type dispatch and handle lock: ~1 µs a message.
    The node must not destroy the publisher while it is in use.
    """
    publish: Callable[[bytes], None] = publisher.handle.publish_raw
    return publish


def make_executor(kind: str, context: Context | None = None) -> Executor:
    """Return the EventsExecutor (``events``, the fast default) or a SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; allowed: 'events', 'single'")


def spin_until_finished(executor: Executor, nodes: Sequence[ProcessNode],
                        tick: Callable[[], None] | None = None) -> None:
    """Spin until every node is finished or one failed.

    The EventsExecutor of rclpy 7.1.6 can hang in a spin without timeout, so
    this spins in slices of 0.1 s and calls ``tick`` (if given) after each.

    Raises:
        ExternalShutdownException: if SIGINT/SIGTERM shut the context down.
    """
    while True:
        waiting = [n.finished for n in nodes if not n.finished.done()]
        if not waiting or any(n.exit_code() not in (-1, ExitCode.OK) for n in nodes):
            return
        if not nodes[0].context.ok():  # SIGINT/SIGTERM: rclpy's handler shut the context down
            raise ExternalShutdownException()
        if STOP_REQUESTED.is_set():  # our handler (main_for): stop here, between callbacks, never inside one
            raise KeyboardInterrupt
        executor.spin_until_future_complete(waiting[0], timeout_sec=0.1)
        if tick is not None:
            tick()


def close_all(executor: Executor | None, nodes: Sequence[Node], context: Context | None = None) -> None:
    """Tear down in the order that frees every DDS entity now.

    The executor first (it holds the nodes' handles), then the nodes, then the context.
    """
    if executor is not None:
        executor.shutdown()
    for node in nodes:
        node.destroy_node()
    try_shutdown(context=context)


def wait_for_acks(nodes: Sequence[Node], timeout_s: float = 2.0) -> None:
    """Wait, at most ``timeout_s`` in all, until the loop topics' last messages are acknowledged.

    A node that exits right after its last publish could otherwise take that
    message with it (reliable QoS delivers only while the writer lives).
    """
    deadline = time.monotonic() + timeout_s
    for node in nodes:
        loop = {node.resolve_topic_name(t.name) for t in (*LOOP_TOPICS, *PICKOFF_TOPICS)}
        for pub in node.publishers:
            if pub.topic_name in loop:
                left = max(deadline - time.monotonic(), 0.0)
                if not pub.wait_for_all_acked(Duration(seconds=left)):
                    Node.get_logger(node).warning(f"last messages on '{pub.topic_name}' not acknowledged")


STOP_REQUESTED = threading.Event()
"""Set by SIGINT/SIGTERM in a node's own process; ``spin_until_finished`` stops at its next slice."""


def request_stop(signum: int, frame: object) -> None:
    """SIGINT and SIGTERM: ask the spin to stop (within its 0.1 s slice).

    Raising here would interrupt whatever callback runs, e.g. the recorder in the middle of writing an
    mcap chunk, which left a truncated bag (seen once on a clean clone).
    """
    STOP_REQUESTED.set()


def _ros_arguments(args: Sequence[str]) -> list[str]:
    """What follows ``--ros-args`` on a command line (nothing if it has none)."""
    return list(args[args.index("--ros-args") + 1:]) if "--ros-args" in args else []


def command_line_parameters(args: Sequence[str]) -> list[tuple[str, str]]:
    """The ``-p name:=value`` (``--param``) pairs among the ROS arguments of a command line."""
    ros = _ros_arguments(args)
    pairs = []
    for flag, arg in zip(ros[:-1], ros[1:], strict=True):
        if flag in ("-p", "--param") and ":=" in arg:
            name, _, value = arg.partition(":=")
            pairs.append((name, value))
    return pairs


def check_command_line_parameters(args: Sequence[str]) -> None:
    """Validate each ``-p`` of a known name as rcl parses it (YAML), before rcl sees it.

    rcl keeps a params file's value when a ``-p`` of another type follows it: ``-p robust.rho:=abc``
    after ``--params-file`` ran silently with ρ = 0.

    Raises:
        ParameterError: naming the ``-p`` and what is allowed.
    """
    for name, text in command_line_parameters(args):
        if name not in SCHEMA.specs:
            continue  # an unknown name is refused, with the closest known one, by the node
        try:
            value = load_yaml(text)
        except yaml.YAMLError:
            value = text
        try:
            SCHEMA.resolve([(name, value)])
        except ParameterError as exc:
            raise ParameterError(f"-p {name}:={text}: {exc}") from None


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among the ROS arguments of a command line."""
    ros = _ros_arguments(args)
    return [ros[i + 1] for i, a in enumerate(ros[:-1]) if a == "--params-file"]


def without_parameters(args: Sequence[str]) -> list[str]:
    """``args`` without the ``--params-file`` and ``-p`` pairs (what rcl would refuse; the remaps stay)."""
    kept: list[str] = []
    skip = False
    for arg in args:
        if skip:
            skip = False
        elif arg in ("--params-file", "-p", "--param"):
            skip = True
        else:
            kept.append(arg)
    return kept


def refused(node_class: type[ProcessNode], exc: ParameterError, init_args: Sequence[str] | None = None) -> int:
    """Say why the node is refused (one line), stop the run it would have joined (``announce_refusal``): exit 2.

    ``init_args``: the command line to initialise rclpy with, if it is not yet (a refusal before ``rclpy.init``).
    """
    print(f"[{node_class.node_name}] error: {exc}", file=sys.stderr)
    if getattr(node_class, "group", "") in PEER_GROUPS:  # the plant would run on without it
        if init_args is None:
            announce_refusal(node_class.node_name, str(exc), stopped=STOP_REQUESTED)
        else:  # before main_for's own signal handlers: installed for the wait only
            previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
            context = Context()
            try:
                rclpy.init(args=list(init_args), context=context, signal_handler_options=SignalHandlerOptions.NO)
                announce_refusal(node_class.node_name, str(exc), context, STOP_REQUESTED)
            finally:
                try_shutdown(context=context)
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
    return ExitCode.BAD_INPUT


def main_for(node_class: type[ProcessNode], argv: Sequence[str] | None = None) -> int:
    """The Jazzy ``main()`` of one node in its own process; returns the exit code.

    Args:
        node_class: The node to run.
        argv: Command line (default ``sys.argv``); ``--executor events|single``
            chooses the executor, ROS arguments follow ``--ros-args``.
    """
    args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog=node_class.node_name)
    parser.add_argument("--executor", choices=EXECUTORS, default="events",
                        help="executor (default: events, the fast one)")
    try:  # rcl would fail on a bad file with a traceback; the schema says what is wrong in one line
        SCHEMA.load_files(*params_files(args))
        check_command_line_parameters(args)
    except ParameterError as exc:
        return refused(node_class, exc, without_parameters(args))
    try:
        own_args = remove_ros_args(args)
    except RCLInvalidROSArgsError as exc:  # rcl's traceback, e.g. for -p gyro.axes:=[x, y, z]: its y is a bool
        why = str(exc).split(", at ")[0]
        print(f"[{node_class.node_name}] error: {why} (rcl reads YAML 1.1: y, n, yes, no, on, off are bools; "
              "quote a string: ['x', 'y', 'z'])", file=sys.stderr)
        return ExitCode.BAD_INPUT
    opts = parser.parse_args(own_args[1:])
    # Our own handlers: rclpy's would shut the context down at once, and a stopped node could not
    # tell its peers (who would then wait for their whole lockstep.timeout). Installed before rclpy.init,
    # which takes seconds on a loaded machine: a signal during it stops the node at its first spin.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    freed = reclaim_stale_segments()  # of nodes SIGKILLed earlier: Fast DDS leaves them in /dev/shm
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: ProcessNode | None = None
    executor = None
    stopped = False  # by a signal: exit 0 whatever the node's state
    try:
        try:
            node = node_class(process_args=args)
        except ParameterError as exc:
            return refused(node_class, exc)
        if freed:
            node.logger.info(f"removed {freed / 2**20:.1f} MiB of shared memory that dead Fast DDS participants "
                             "left in /dev/shm")
        for warning in node.unapplied_overrides(args):
            node.logger.warning(warning)
        if line := node.startup_line():
            node.logger.info(line)
        executor = make_executor(opts.executor)
        executor.add_node(node)
        # The heap built so far (numba, numpy, rclpy, the node: ~1.5e5 objects) is left out of the collector's
        # full passes: one took 88 ms in gyro_node (rare: a full pass waits for a quarter of the heap to be new).
        gc.freeze()
        spin_until_finished(executor, [node])
        if STOP_REQUESTED.is_set() and node.exit_code() != ExitCode.OK:
            raise KeyboardInterrupt  # signalled while a peer's stop also arrived: a requested stop
        code = node.exit_code()
        stop_why: str | None = f"failed: {node.failure}" if node.failure_is_cause else node.passed_on
        if code != ExitCode.OK and stop_why and node.context.ok():
            # Its peers stop within a second instead of waiting for their lockstep timeout.
            node.announce_stop(stop_why)
        wait_for_acks([node])
        if code == ExitCode.OK and (line := node.summary_line()):
            node.logger.info(line)
        return code
    except (KeyboardInterrupt, ExternalShutdownException):
        # A requested stop, as in ros2/demos: the peers are told, outputs closed in `finally`, exit 0.
        stopped = True
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)  # a second Ctrl-C must not cut the goodbye short
        if node is not None and not node.finished.done() and node.context.ok():
            try:
                node.announce_stop("stopped by signal")
            except Exception:  # noqa: BLE001 - the context may be gone; the peers then time out
                pass
        print(f"[{node_class.node_name}] stopped by signal", file=sys.stderr)
        return ExitCode.OK
    finally:
        if node is not None:
            node.close_outputs()
        # Deleting the DDS participant can livelock while holding the GIL (see exit_deadline); the run
        # is over and its outputs closed, so a deadline ends the process with its exit code.
        code = node.exit_code() if node is not None and node.finished.done() and not stopped else ExitCode.OK
        arm_exit_deadline(TEARDOWN_LIMIT_S, max(int(code), 0))
        close_all(executor, [node] if node is not None else [])
