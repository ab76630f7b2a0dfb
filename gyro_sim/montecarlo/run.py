"""Running a study: chunks of members are tasks, each one batch core call per batch key.

The chunks run in this process on ``workers`` threads (the compiled core releases the GIL, and so do
numpy's draws: no start-up, 1.6× one thread on two cores, as fast as two worker processes), or as Dask
tasks: on a ``LocalCluster`` of worker processes (``processes``) or on an existing cluster
(``scheduler="tcp://host:8786"``). A chunk's members are its own: their parameters come from the spec
and their index, so the table does not depend on the chunking or the workers.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from gyro_sim.core.machine import usable_cores
from gyro_sim.core.parameters import Value
from gyro_sim.loop.batch import METRICS, batch_key, simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.montecarlo.spec import Member, MonteCarloSpec

Row = dict[str, Any]
"""One member: ``member``, ``point``, its parameters (by name), ``steps``, ``adaptive`` and ``METRICS``."""
DEFAULT_CHUNK = 250
"""Members per task: ~7 s of work at 40,000 steps, ~16 MB of disturbance blocks per task."""


def member_config(base_values: Mapping[str, Value], member: Member) -> LoopConfig:
    """The member's run configuration (its overrides on the base files)."""
    return LoopConfig.from_values(SCHEMA.resolve(member.overrides.items(), base_values))


class _Stopped(Exception):
    """A task given up between two chunks of steps because the study was interrupted."""


def run_members(base_values: Mapping[str, Value], members: Sequence[Member],
                stop: threading.Event | None = None) -> list[Row]:
    """One task: simulate ``members`` (batched by ``batch_key``) and return their rows.

    Only the metrics leave the task; the trajectories are reduced inside ``simulate_batch``. A set
    ``stop`` ends the task after the chunk of steps that runs (``_Stopped``).
    """

    def check(_: int) -> None:
        if stop is not None and stop.is_set():
            raise _Stopped

    cfgs = [member_config(base_values, m) for m in members]
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, cfg in enumerate(cfgs):
        groups.setdefault(batch_key(cfg), []).append(i)
    rows: list[Row] = [{"member": m.index, "point": m.point, **m.overrides, "steps": c.steps,
                        "adaptive": c.law.adaptive}
                       for m, c in zip(members, cfgs, strict=True)]
    for indices in groups.values():
        result = simulate_batch([cfgs[i] for i in indices], progress=None if stop is None else check)
        for name in METRICS:
            values = result.metrics[name]
            for j, i in enumerate(indices):
                rows[i][name] = float(values[j])
    return rows


def chunks(spec: MonteCarloSpec, members: Sequence[Member], size: int) -> list[list[Member]]:
    """Consecutive members of one grid point, at most ``size`` per chunk."""
    out: list[list[Member]] = []
    for point in range(len(spec.points)):
        mine = [m for m in members if m.point == point]
        out += [mine[i:i + size] for i in range(0, len(mine), size)]
    return out


@dataclass(frozen=True)
class Engine:
    """Where the chunks run.

    Attributes:
        workers: Threads of this process that run the chunks (1: one after the other), or with
            ``processes`` the worker processes of a Dask LocalCluster.
        scheduler: Address of an existing Dask scheduler (``tcp://host:8786``); overrides ``workers``.
        processes: Run the workers as a Dask LocalCluster of processes (each loads numba: ~3-5 s).
    """

    workers: int = 1
    scheduler: str | None = None
    processes: bool = False

    @property
    def label(self) -> str:
        """How the study ran, for the report."""
        if self.scheduler:
            return f"Dask cluster at {self.scheduler}"
        if self.workers == 1:
            return "this process"
        return (f"Dask LocalCluster of {self.workers} worker processes" if self.processes else
                f"{self.workers} threads of this process")


CONNECT_TIMEOUT_S = 5.0
"""How long a scheduler may take to answer as one (an HTTP server at its address hung the study > 60 s)."""


def probe_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Check that a ``tcp://`` address answers as a Dask server does: it sends its handshake on accept.

    An HTTP server there sends nothing, and Dask's Client waited on it past its own timeout (> 60 s).
    Other protocols (tls://, ucx://) are left to Dask.

    Raises:
        OSError: (a ``TimeoutError`` or a refused connection) saying which.
    """
    if not address.startswith("tcp://"):
        return
    host, _, port = address.removeprefix("tcp://").rpartition(":")
    if not host:
        host, port = port, "8786"
    with socket.create_connection((host, int(port)), timeout=timeout_s) as conn:
        try:
            if not conn.recv(8):
                raise OSError(f"{address} closed the connection without a Dask handshake")
        except TimeoutError:
            raise TimeoutError(f"{address} sent no Dask handshake within {timeout_s:g} s: not a Dask "
                               "scheduler") from None


def default_workers() -> int:
    """One worker per core this process may use."""
    return usable_cores()


def auto_workers(spec: MonteCarloSpec, chunk: int = DEFAULT_CHUNK) -> int:
    """``default_workers()`` threads, but no more than the study has chunks."""
    per_point = -(-spec.members // chunk)
    return max(1, min(default_workers(), per_point * spec.point_count))


class StudyInterrupted(Exception):
    """Ctrl-C (SIGINT) during a study: the rows of the chunks that had finished, in member order."""

    def __init__(self, rows: list[Row], total: int) -> None:
        super().__init__(f"interrupted: {len(rows)} of {total} members finished")
        self.rows, self.total = rows, total


def run_study(spec: MonteCarloSpec, engine: Engine = Engine(), chunk: int = DEFAULT_CHUNK,
              progress: Callable[[int, int], None] | None = None) -> list[Row]:
    """Every member's row, in member order.

    Args:
        spec: The validated spec.
        engine: Where to run the chunks.
        chunk: Members per task.
        progress: Called with (members done, members in all) as chunks finish.

    Raises:
        ParameterError: if a member's parameters are invalid (before anything runs).
        StudyInterrupted: on Ctrl-C, with the rows that had finished (the workers are stopped).
    """
    members = spec.members_all()
    for m in members:  # every configuration builds before the first step
        member_config(spec.base_values, m)
    parts = chunks(spec, members, chunk)
    total, done = len(members), 0
    rows: list[Row] = []
    if engine.scheduler is None and engine.workers == 1:
        try:
            for part in parts:
                rows += run_members(spec.base_values, part)
                done += len(part)
                if progress is not None:
                    progress(done, total)
        except KeyboardInterrupt:
            raise StudyInterrupted(rows, total) from None
        return rows
    if engine.scheduler is None and not engine.processes:
        return _on_threads(spec.base_values, parts, engine.workers, total, progress)
    from dask.distributed import Client, LocalCluster
    from dask.distributed import as_completed as dask_completed

    cluster = None
    try:
        cluster = None if engine.scheduler else LocalCluster(n_workers=engine.workers, threads_per_worker=1,
                                                             processes=True, dashboard_address=":0")
        if engine.scheduler:
            probe_scheduler(engine.scheduler)
        with Client(engine.scheduler or cluster, timeout=CONNECT_TIMEOUT_S) as client:
            base = client.scatter(dict(spec.base_values), broadcast=True)
            futures = [client.submit(run_members, base, part, pure=False) for part in parts]
            try:
                for future in dask_completed(futures):
                    part_rows = future.result()
                    rows += part_rows
                    done += len(part_rows)
                    if progress is not None:
                        progress(done, total)
            except KeyboardInterrupt:
                client.cancel(futures)  # a scheduler's workers stop too, not only this client
                raise
    except KeyboardInterrupt:
        raise StudyInterrupted(sorted(rows, key=lambda r: int(r["member"])), total) from None
    finally:
        if cluster is not None:
            cluster.close()
    return sorted(rows, key=lambda r: int(r["member"]))


def _on_threads(base_values: Mapping[str, Value], parts: Sequence[Sequence[Member]], threads: int, total: int,
                progress: Callable[[int, int], None] | None) -> list[Row]:
    """The chunks on ``threads`` threads of this process.

    On Ctrl-C the running ones stop after their chunk of steps; the finished ones' rows are kept
    (``StudyInterrupted``).
    """
    stop = threading.Event()
    rows: list[Row] = []
    pool = ThreadPoolExecutor(threads, thread_name_prefix="gyro_montecarlo")
    futures: list[Future[list[Row]]] = []
    try:
        futures = [pool.submit(run_members, base_values, part, stop) for part in parts]
        for future in as_completed(futures):
            rows += future.result()
            if progress is not None:
                progress(len(rows), total)
    except KeyboardInterrupt:
        stop.set()
        pool.shutdown(wait=True, cancel_futures=True)
        rows = [r for f in futures if f.done() and not f.cancelled() and f.exception() is None for r in f.result()]
        raise StudyInterrupted(sorted(rows, key=lambda r: int(r["member"])), total) from None
    finally:
        stop.set()  # an error in one task: the others stop after their chunk of steps
        pool.shutdown(wait=True, cancel_futures=True)
    return sorted(rows, key=lambda r: int(r["member"]))


def meets(row: Row, metric: str, bounds: Mapping[str, float]) -> bool:
    """Does the member meet the bounds on one metric?

    NaN passes only where the metric does not apply (the Ω̂, K̂, D̂ errors of the dull law, which
    estimates nothing); a diverged member meets nothing.
    """
    value = float(row[metric])
    if row.get("diverged") and metric != "diverged":
        return False
    if np.isnan(value):
        return metric.startswith(("omega_error", "k_error", "d_error")) and not row["adaptive"]
    return not any((bound == "max" and value > limit) or (bound == "min" and value < limit)
                   or (bound == "abs_max" and abs(value) > limit) for bound, limit in bounds.items())


def success(row: Row, criteria: Mapping[str, Mapping[str, float]]) -> bool:
    """Does the member meet every bound of ``criteria``?"""
    return all(meets(row, metric, bounds) for metric, bounds in criteria.items())
