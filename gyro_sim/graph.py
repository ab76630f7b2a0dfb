"""The loop's nodes in one process, on one executor, with a private Context.

``node_graph`` is the one place that sets up and tears down such a graph;
``run_graph`` (the closed loop), ``play`` and ``run_reestimation`` (the replay
tools) and the tests use it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.impl.logging_severity import LoggingSeverity
from rclpy.parameter import Parameter

from gyro_controller.controller_node import ControllerNode
from gyro_estimator.estimator_node import EstimatorNode
from gyro_sim.bag.player_node import PlayerNode
from gyro_sim.bag.recorder_node import RecorderNode
from gyro_sim.bag.trajectory import trajectory_from_raw
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import LOOP_TOPIC_NAMES, RECORDER_WINDOW, Value
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.plant_node import PlantNode
from gyro_sim.ros.loop_node import LoopNode
from gyro_sim.ros.runtime import (
    STOP_REQUESTED,
    ProcessNode,
    close_all,
    make_executor,
    spin_until_finished,
    wait_for_acks,
)
from gyro_sim.ros.timers import steady_timer
from gyro_sim.ros.topics import CLOCK, CONTROL, ESTIMATES, MEASURED, STATE

NodeT = TypeVar("NodeT", bound=ProcessNode)


@dataclass(frozen=True)
class GraphRun:
    """Result of one run of the graph.

    Attributes:
        cfg: The run's configuration, as the nodes built it from the files and overrides.
        trajectory: What went over the topics, as the recorder received it.
        exit_codes: {node name: exit code}.
        wall_time: Wall time from the plant's step 0 to its last step [s] (no start-up).
        steps_per_second: Closed-loop steps per wall-clock second.
        ignored: {node name: {topic: messages of other runs it ignored}} (nodes that ignored any).
    """

    cfg: LoopConfig
    trajectory: Trajectory
    exit_codes: dict[str, int]
    wall_time: float
    steps_per_second: float
    ignored: dict[str, dict[str, int]] = field(default_factory=dict)


class GraphError(RuntimeError):
    """A node of the graph failed; the message names it and its error."""


@contextmanager
def node_graph(factories: Sequence[Callable[[Context], NodeT]], *, executor: str = "events",
               domain_id: int | None = None) -> Iterator[tuple[Executor, list[NodeT]]]:
    """Create nodes in a private Context on one executor; tear all down on exit.

    Args:
        factories: One callable per node, given the Context.
        executor: ``events`` or ``single``.
        domain_id: ROS domain id; None takes ROS_DOMAIN_ID.

    Yields:
        (executor, nodes), the nodes already added to the executor.
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes: list[NodeT] = []
    ex = None
    try:
        for make in factories:
            nodes.append(make(context))
        ex = make_executor(executor, context)
        for node in nodes:
            ex.add_node(node)
        yield ex, nodes
    finally:
        close_all(ex, nodes, context)


def exit_codes(nodes: Sequence[ProcessNode]) -> dict[str, int]:
    """{node name: exit code}, -1 for a node that had not finished."""
    return {n.get_name(): n.exit_code() for n in nodes}


def run_graph(
    param_files: Sequence[str | Path],
    *,
    overrides: Mapping[str, Value] | None = None,
    bag: str | Path | None = None,
    storage: str = "mcap",
    executor: str = "events",
    domain_id: int | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> GraphRun:
    """Run plant, controller, estimator (adaptive laws) and recorder in this process.

    Args:
        param_files: ROS 2 parameter YAML files, as for ``--params-file``.
        overrides: Extra parameter values for every node {name: value}.
        bag: Bag directory to write, or None to keep the run in memory only.
        storage: ``mcap`` or ``sqlite3``.
        executor: ``events`` (fast) or ``single``.
        domain_id: ROS domain id; None takes ROS_DOMAIN_ID.
        progress: Called once a second of wall time with (steps done, steps, steps/s).

    Returns:
        The configuration, the recorded trajectory and the nodes' exit codes.

    Raises:
        GraphError: if a node exits non-zero.
        ParameterError: on a bad parameter, before any step.
    """
    cfg = LoopConfig.from_files(*param_files, overrides=dict(overrides or {}))
    adaptive = cfg.law.adaptive
    # In memory, /clock adds nothing to the trajectory; a bag records it (it is the sim clock).
    topics = [STATE, CONTROL] + ([ESTIMATES] if adaptive else []) + ([CLOCK] if bag else [])
    # behind a pick-off the recorder adds what the loop saw ('measured_position', 'observed_state') by itself
    common = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    per_node: dict[type[LoopNode], list[Parameter]] = {
        PlantNode: [Parameter("lockstep.subscribers", value=3 if adaptive else 2),
                    Parameter("lockstep.recorder_window", value=RECORDER_WINDOW)],
        ControllerNode: [],
        EstimatorNode: [],
        RecorderNode: [Parameter("recorder.path", value=str(bag or "")),
                       Parameter("recorder.storage", value=storage),
                       Parameter("recorder.topics", value=topics)],
    }
    classes: list[type[LoopNode]] = [PlantNode, ControllerNode, *([EstimatorNode] if adaptive else []), RecorderNode]
    cli = ["--ros-args"] + [a for f in param_files for a in ("--params-file", str(f))]

    def factory(cls: type[LoopNode]) -> Callable[[Context], LoopNode]:
        extra = {"keep": True} if cls is RecorderNode else {}
        return lambda c: cls(context=c, cli_args=cli, parameter_overrides=common + per_node[cls], **extra)

    with node_graph([factory(cls) for cls in classes], executor=executor, domain_id=domain_id) as (ex, nodes):
        plant, recorder = nodes[0], nodes[-1]
        assert isinstance(plant, PlantNode) and isinstance(recorder, RecorderNode)
        plant.logger.set_level(LoggingSeverity.WARN)  # its rate line would repeat ours
        # A busy in-process lockstep keeps the spin from returning to see a requested stop (gyro_run's
        # SIGINT/SIGTERM); a timer runs among the callbacks and ends the run between steps.
        steady_timer(plant, 0.1, lambda: plant.interrupt() if STOP_REQUESTED.is_set() else None)
        t0 = time.monotonic()
        if progress is not None:  # a timer: a busy EventsExecutor returns from its spin only at the end
            steady_timer(plant, 1.0, lambda: progress(plant.step, cfg.steps, plant.step / (time.monotonic() - t0)))
        spin_until_finished(ex, nodes)
        # A run that failed early may stop before every node's latched run_parameters reached
        # the recorder; the bag needs them to be analysable, so wait for them (at most 1 s).
        deadline = time.monotonic() + 1.0
        names = [n.get_fully_qualified_name() for n in nodes]
        while recorder.missing_parameters(names) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        wall = (plant.finished_at or time.monotonic()) - (plant.started_at or t0)
        codes = exit_codes(nodes)
        failed = {k: v for k, v in codes.items() if v != ExitCode.OK}
        if failed:
            for n in nodes:  # the bag says why the run stopped, as the peers' stops say it across processes
                if n.failure and n.failure_is_cause:
                    recorder.record_stop(n.get_fully_qualified_name(), f"failed: {n.failure}")
            reasons = "; ".join(f"{n.get_name()}: {n.failure}" for n in nodes if n.failure)
            raise GraphError(f"nodes failed: {failed}"
                             + (f" ({reasons})" if reasons else " (see their log lines above)"))
        wait_for_acks(nodes)
        traj = trajectory_from_raw(recorder.raw, cfg, plant.final_state)
        ignored = {n.get_name(): dict(n.guard.foreign) for n in nodes if n.guard.foreign}
        return GraphRun(cfg, traj, codes, wall, cfg.steps / wall, ignored)


def record(param_files: Sequence[str | Path], overrides: Mapping[str, Value] | None = None,
           timeout: float = 60.0, before_teardown: Callable[[], None] | None = None) -> RecorderNode:
    """Record a loop that runs elsewhere (other processes) with a recorder in this process.

    The recorder keeps every message in memory (``RecorderNode.raw``) and ends when
    the run is recorded, fails, or ``timeout`` seconds of wall time have passed.
    ``before_teardown`` runs after that, before the recorder's participant is deleted: wait there for
    the peers' processes to end. Fast DDS 2.14 can deadlock deleting a participant while a discovery
    callback of a leaving peer is in flight (Fast-DDS#6513): seen once here, the test process spinning
    in ``rcl_node_fini`` for 12 minutes as the three node processes ended with the recording.

    Returns:
        The finished recorder node (already destroyed: read its ``raw``, ``first_at``, ``last_at``).
    """
    cli = ["--ros-args"] + [a for p in param_files for a in ("--params-file", str(p))]
    params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]

    def make(c: Context) -> RecorderNode:
        return RecorderNode(keep=True, context=c, cli_args=cli, parameter_overrides=params)

    with node_graph([make]) as (executor, [node]):
        deadline = time.monotonic() + timeout

        def tick() -> None:
            if time.monotonic() > deadline:
                node.fail(f"no complete recording after {timeout:g} s")

        spin_until_finished(executor, [node], tick)
        if before_teardown is not None:
            before_teardown()
        return node


def play(bag: Path, **player: Value) -> int:
    """Play ``bag`` with a player_node in this process; ``player`` sets ``player.*`` parameters."""
    overrides = [Parameter("player.bag", value=str(bag))] + [Parameter(f"player.{k}", value=v)
                                                             for k, v in player.items()]
    with node_graph([lambda c: PlayerNode(context=c, parameter_overrides=overrides)]) as (ex, nodes):
        spin_until_finished(ex, nodes)
        return max(exit_codes(nodes).values())


def run_reestimation(bag: Path, params_file: Path, new_bag: Path, overrides: Mapping[str, Value],
                     timeout: float = 600.0, pick_off: bool = False) -> dict[str, int]:
    """Replay ``bag``'s state, control and clock in lockstep into a fresh estimator.

    The estimator gets ``params_file`` (the recorded parameters) and ``overrides``;
    a recorder writes state, the new estimates, control and clock to ``new_bag``.
    ``pick_off``: the run's loop read a pick-off; the measured position is played too (and recorded, with the new
    filter's observed state), and the Kalman filter answers step k's sample with θ̂_k (the other estimators answer
    state k with θ̂_{k+1}).

    Returns:
        The nodes' exit codes.
    """
    cli = ["--ros-args", "--params-file", str(params_file)]
    played = [STATE, MEASURED, CONTROL, CLOCK] if pick_off else [STATE, CONTROL, CLOCK]
    factories: list[Callable[[Context], ProcessNode]] = [
        lambda c: RecorderNode(context=c, cli_args=cli, parameter_overrides=[
            Parameter("recorder.path", value=str(new_bag)),
            Parameter("recorder.topics", value=LOOP_TOPIC_NAMES)]),
        lambda c: EstimatorNode(context=c, cli_args=cli,
                                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]),
        lambda c: PlayerNode(context=c, parameter_overrides=[
            Parameter("player.bag", value=str(bag)), Parameter("player.mode", value="lockstep"),
            Parameter("player.topics", value=played),
            Parameter("player.lockstep_topic", value=ESTIMATES), Parameter("player.reply_ahead", value=not pick_off)]),
    ]
    deadline = time.monotonic() + timeout

    def tick() -> None:
        if time.monotonic() > deadline:
            raise TimeoutError("the re-estimation did not finish in time")

    with node_graph(factories) as (ex, nodes):
        spin_until_finished(ex, nodes, tick)
        return exit_codes(nodes)
