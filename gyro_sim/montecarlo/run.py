"""Running a study: chunks of members are Dask tasks, each one batch core call per batch key.

With one worker and no scheduler the chunks run in this process (no Dask set-up at all);
otherwise on a ``LocalCluster`` of that many worker processes, or on an existing cluster
(``scheduler="tcp://host:8786"``). A chunk's members are its own: their parameters come
from the spec and their index, so the table does not depend on the chunking or the workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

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


def run_members(base_values: Mapping[str, Value], members: Sequence[Member]) -> list[Row]:
    """One task: simulate ``members`` (batched by ``batch_key``) and return their rows.

    Only the metrics leave the task; the trajectories are reduced inside ``simulate_batch``.
    """
    cfgs = [member_config(base_values, m) for m in members]
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, cfg in enumerate(cfgs):
        groups.setdefault(batch_key(cfg), []).append(i)
    rows: list[Row] = [{"member": m.index, "point": m.point, **m.overrides, "steps": c.steps,
                        "adaptive": c.law.adaptive}
                       for m, c in zip(members, cfgs, strict=True)]
    for indices in groups.values():
        result = simulate_batch([cfgs[i] for i in indices])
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
        workers: Worker processes of a local cluster; 1 runs in this process (no Dask).
        scheduler: Address of an existing Dask scheduler (``tcp://host:8786``); overrides ``workers``.
    """

    workers: int = 1
    scheduler: str | None = None

    @property
    def label(self) -> str:
        """How the study ran, for the report."""
        if self.scheduler:
            return f"Dask cluster at {self.scheduler}"
        return "this process" if self.workers == 1 else f"Dask LocalCluster of {self.workers} worker processes"


def default_workers() -> int:
    """One worker per core this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


STEP_COST_S = {"gradient": 1e-7, "least_squares": 1.5e-6}
"""Seconds of one core a member-step takes in the batch core, by estimator (bench/core.py: ~80 ns and
~1.3 µs, rounded up)."""
CLUSTER_PAYS_S = 15.0
"""One-core work below which a local cluster is slower than this process: starting two workers, each
importing numba and loading the kernels, takes ~3-5 s of the machine (bench/montecarlo.py)."""


def auto_workers(spec: MonteCarloSpec) -> int:
    """``default_workers()``, or 1 for a study too small for a cluster to pay (``CLUSTER_PAYS_S``)."""
    work = 0.0
    for point in spec.points:
        values = spec.base_values | spec.fixed | point
        steps = float(values["horizon"]) / float(values["dt"])  # type: ignore[arg-type]
        work += spec.members * steps * STEP_COST_S.get(str(values["estimator.method"]), STEP_COST_S["least_squares"])
    return 1 if work < CLUSTER_PAYS_S else default_workers()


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
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        cluster = None if engine.scheduler else LocalCluster(n_workers=engine.workers, threads_per_worker=1,
                                                             processes=True, dashboard_address=":0")
        with Client(engine.scheduler or cluster) as client:
            base = client.scatter(dict(spec.base_values), broadcast=True)
            futures = [client.submit(run_members, base, part, pure=False) for part in parts]
            try:
                for future in as_completed(futures):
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
