"""A gyro that runs as long as its clock does: the compiled loop advanced to the step a clock has reached.

``gyro_node``'s core, without rclpy. Its members are the gyro's axes — one device, or a triad of
independent ones (each its own seed, tolerance draw and noise) — run by ``Members`` on a horizon that
never comes. The true rate is the rate profile or the robot's samples, each acting from the first
control period at or after its stamp (zero-order hold, as ``rate.profile: topic``); the output is the
rate output every ``imu.rate`` interval, the same numbers ``gyro_simulate --rate-out`` writes.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.rate_output import published_variance
from gyro_sim.core.draws import generator
from gyro_sim.core.model import VARIATION_ENTRIES
from gyro_sim.core.parameters import GYRO_AXES, ParameterError, Value, as_float, as_int, as_strs
from gyro_sim.core.rate_profile import RateProfile, first_period
from gyro_sim.loop.compiled import ChunkInputs, RateMeans
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members, recording_of

MIN_BLOCK = 500
"""About the control periods a compiled call runs (0.5 ms for the paper's 1 µs period): fewer cost more in Python
than in the loop, more delay a sample by their compute (a sample waits for the block of its last period)."""
BLOCKS_AHEAD = 4
"""Blocks whose data are tabulated ahead."""
TRUTH_AHEAD_S = 60.0
"""A true-rate sample stamped more than this [s] after the gyro's clock is refused (``TruthSamples.add``)."""
LIVE_STEPS = 2**62
"""The horizon of a live run (steps): never reached (1.5e5 years of 1 µs periods)."""
AXIS_CHILD = {"x": 11, "y": 12}
"""Child streams of ``disturbance.seed`` that give axes x and y their seeds; z keeps ``disturbance.seed``, so the
z axis of a triad is the one-axis gyro."""
TOLERANCE_CHILD = 5
"""Child stream of an axis's seed that draws its device's tolerance (``gyro.tolerance``)."""


def axis_seed(seed: int, axis: str) -> int:
    """The seed of ``axis``'s device (``disturbance.seed`` of its run)."""
    if axis == "z":
        return seed
    return int(generator(seed, AXIS_CHILD[axis]).integers(2**31 - 1))


def axis_values(values: Mapping[str, Value], axis: str) -> dict[str, Value]:
    """The parameter values of ``axis``'s device: its seed and, with ``gyro.tolerance`` > 0, its drawn plant."""
    seed = axis_seed(as_int(values["disturbance.seed"]), axis)
    own: dict[str, Value] = {**values, "disturbance.seed": seed}
    tolerance = as_float(values["gyro.tolerance"])
    if tolerance > 0.0:
        draws = generator(seed, TOLERANCE_CHILD).uniform(-tolerance, tolerance, len(VARIATION_ENTRIES))
        for name, draw in zip(VARIATION_ENTRIES, draws, strict=True):
            own[f"variation.{name}"] = as_float(values[f"variation.{name}"]) + float(draw)
    return own


def gyro_axes(values: Mapping[str, Value]) -> list[str]:
    """``gyro.axes``, checked: a non-empty subset of x, y, z without repeats, in the order given.

    Raises:
        ParameterError: naming the parameter and what is allowed.
    """
    axes = as_strs(values["gyro.axes"])
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= set(GYRO_AXES):
        raise ParameterError(f"parameter 'gyro.axes' = {axes}; allowed: a non-empty subset of ['x', 'y', 'z'] "
                             "without repeats, e.g. ['z'] or ['x', 'y', 'z']")
    return axes


def axis_configs(values: Mapping[str, Value], truth: bool) -> list[LoopConfig]:
    """The run configuration of each axis of ``gyro.axes`` (horizon ``LIVE_STEPS``).

    ``truth``: the rate comes from the robot's samples (the profile's parameters are not used).

    Raises:
        ParameterError: on a bad value, or a loop without a rate output (a law without an estimator,
            ``imu.rate`` 0).
    """
    cfgs = []
    for axis in gyro_axes(values):
        cfg = LoopConfig.from_values(axis_values(values, axis))
        if not cfg.law.adaptive:
            raise ParameterError(f"parameter 'law' = '{cfg.law.name}' has no estimator, so no rate output; "
                                 "allowed for gyro_node: an adaptive law (abc, park, ftr)")
        if cfg.imu_periods == 0:
            raise ParameterError("parameter 'imu.rate' = 0 turns the gyro's output off; allowed for gyro_node: > 0")
        rate = (RateProfile("topic", offset=cfg.physical.omega_z / cfg.physical.omega0, dt=cfg.dt) if truth
                else cfg.rate)
        cfgs.append(dataclasses.replace(cfg, steps=LIVE_STEPS, rate=rate))
    return cfgs


def block_periods(every: int) -> int:
    """Control periods per compiled call for an output every ``every`` periods.

    About ``MIN_BLOCK``, and where it can be a divisor of ``every`` (an interval's last period ends a
    block, so its sample goes out as soon as the clock has passed it); whole intervals when they are shorter.
    """
    if every <= MIN_BLOCK:
        return every * -(-MIN_BLOCK // every)
    divisor = max(d for d in range(1, MIN_BLOCK + 1) if every % d == 0)
    return divisor if 2 * divisor >= MIN_BLOCK else MIN_BLOCK


class TruthSamples:
    """The robot's true rate per axis, held from each sample's first period on.

    Samples must come in stamp order; one older than the newest is superseded (dropped, counted), one
    whose period has been run already acts from the next period to run (counted as late).

    Args:
        axes: Which component of a sample each member takes (``gyro.axes``).
        omega0: ω0 [rad/s] (the loop's rates are in its units).
        offset: Each member's rate before the first sample (non-dimensional).
    """

    def __init__(self, axes: Sequence[str], omega0: float, offset: NDArray[np.float64]) -> None:
        self._components = [GYRO_AXES.index(a) for a in axes]
        self._omega0 = omega0
        self._offset = offset
        self._firsts: list[int] = []
        self._values: list[NDArray[np.float64]] = []
        self._newest = -1  # the newest sample's own first period
        self.received = 0
        """Samples taken (late ones included)."""
        self.late = 0
        """Samples that arrived after their period had been run."""
        self.superseded = 0
        """Samples older than one received before them (dropped)."""
        self.rejected = 0
        """Samples with a rate that is not finite or a stamp too far ahead (dropped)."""

    def add(self, first: int, vector: Sequence[float], next_period: int, ahead: int) -> None:
        """Take a sample (x, y, z) [rad/s] whose stamp is in period ``first``; ``next_period`` is the next to run.

        A sample with a rate that is not finite, or stamped more than ``ahead`` periods after ``next_period``
        (a clock or stamp gone wrong: it would supersede every sample after it), is rejected and counted.
        """
        components = [vector[c] for c in self._components]
        if not all(math.isfinite(v) for v in components) or first > next_period + ahead:
            self.rejected += 1
            return
        if first < self._newest:
            self.superseded += 1
            return
        self._newest = first
        self.received += 1
        if first < next_period:
            self.late += 1
            first = next_period
        values = np.array(components, dtype=np.float64) / self._omega0
        at = bisect.bisect_right(self._firsts, first)
        self._firsts.insert(at, first)
        self._values.insert(at, values)

    def rates(self, k0: int, k1: int) -> NDArray[np.float64]:
        """Ω_z of each member in periods k0 … k1 − 1, (N, k1 − k0); forgets samples superseded by k0."""
        keep = bisect.bisect_right(self._firsts, k0) - 1
        if keep > 0:
            del self._firsts[:keep], self._values[:keep]
        ks = np.arange(k0, k1, dtype=np.int64)
        if not self._firsts:
            return np.ascontiguousarray(np.repeat(self._offset[:, None], len(ks), axis=1))
        firsts = np.array(self._firsts, dtype=np.int64)
        values = np.stack(self._values, axis=1)  # (N, samples)
        i = np.searchsorted(firsts, ks, side="right") - 1
        held: NDArray[np.float64] = np.where(i >= 0, values[:, np.maximum(i, 0)], self._offset[:, None])
        return np.ascontiguousarray(held)


class LiveGyro:
    """The gyro's loops (one per axis, a batch), advanced on demand in blocks of ``block_periods``; no ROS.

    The data of the blocks ahead (the reference, the noise draws) are tabulated in a second thread while
    the compiled loop runs (the compiled loop releases the GIL); the true rate of a block is taken when it
    runs, so a sample of the robot acts as soon as its period has not been run. ``close`` ends the thread.

    Args:
        values: The validated parameter values (``SCHEMA``), ``gyro.*`` included.

    Raises:
        ParameterError: on a bad value (``axis_configs``).
    """

    def __init__(self, values: Mapping[str, Value]) -> None:
        self.axes = gyro_axes(values)
        self.truth_topic = str(values["gyro.truth_topic"])
        self.cfgs = axis_configs(values, bool(self.truth_topic))
        cfg = self.cfgs[0]
        self.dt_ns = cfg.dt_ns
        """Control period [ns]."""
        self.every = cfg.imu_periods
        """Control periods per output sample."""
        self.block = block_periods(self.every)
        """Control periods per compiled call (``block_periods``)."""
        self.omega0 = cfg.physical.omega0
        self.stated_variance = as_float(values["imu.rate_variance"])
        """The variance [(rad/s)²] stated for an estimator without a 1σ (the gradient law)."""
        self.members = Members(self.cfgs)
        n = self.members.count
        self.truth: TruthSamples | None = None
        """The robot's samples (``gyro.truth_topic``), or None: the rate profile."""
        if self.truth_topic:
            self.truth = TruthSamples(self.axes, self.omega0, np.array([c.rate.offset for c in self.cfgs]))
        self._sums, self._counts = np.zeros(n), np.zeros(n, dtype=np.int64)
        self._none = recording_of(n, 0)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="gyro_inputs")
        self._ahead: deque[Future[ChunkInputs]] = deque()
        self._tabulated = 0  # the first period of the blocks not yet submitted

    @property
    def k(self) -> int:
        """The next control period to run (k periods have been run: x_k is the state)."""
        return self.members.k

    def warm(self) -> float:
        """Load the compiled loop (numba loads a cached kernel at its first call: ~1 s) by a call of no period.

        Returns:
            The seconds it took.
        """
        start = time.perf_counter()
        n = self.members.count
        self.members.run_chunk(self.members.chunk_inputs(self.k, self.k), self.k, self._none,
                               RateMeans(self.every, self._sums, self._counts, np.empty((n, 1, 2)),
                                         np.zeros(n, dtype=np.int64)))
        return time.perf_counter() - start

    def add_truth(self, stamp_ns: int, vector: Sequence[float]) -> None:
        """Take the robot's angular velocity (x, y, z) [rad/s] stamped ``stamp_ns`` after the gyro's start."""
        if self.truth is None:
            raise ValueError("this gyro follows its rate profile (gyro.truth_topic is '')")
        self.truth.add(first_period(stamp_ns, self.dt_ns), vector, self.k, round(TRUTH_AHEAD_S * 1e9) // self.dt_ns)

    def advance_to(self, target: int, limit: int | None = None) -> tuple[NDArray[np.int64], NDArray[np.float64],
                                                                          NDArray[np.float64]]:
        """Run the whole blocks that end at or before period ``target`` (at most ``limit`` periods if given).

        Returns:
            The period k of each output sample's last state (its stamp is k·dt after the start), shape (m,); each
            axis's rate [rad/s] and its variance [(rad/s)²] (``published_variance``: the output's 1σ², or
            ``imu.rate_variance`` for an estimator without one), each (N, m).
        """
        parts = []
        end = target if limit is None else min(target, self.k + limit)
        while self.k + self.block <= end:
            parts.append(self._run_block())
        if not parts:
            n = self.members.count
            return np.empty(0, dtype=np.int64), np.empty((n, 0)), np.empty((n, 0))
        return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts], axis=1),
                np.concatenate([p[2] for p in parts], axis=1))

    def _run_block(self) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        k0, k1 = self.k, self.k + self.block
        while len(self._ahead) < BLOCKS_AHEAD:
            self._ahead.append(self._pool.submit(self.members.chunk_inputs, self._tabulated,
                                                 self._tabulated + self.block))
            self._tabulated += self.block
        inputs = self._ahead.popleft().result()
        if self.truth is not None:
            inputs = inputs._replace(rates=self.truth.rates(k0, k1))
        n = self.members.count
        means = np.empty((n, self.block // self.every + 1, 2))
        written = np.zeros(n, dtype=np.int64)
        self.members.run_chunk(inputs, k1, self._none, RateMeans(self.every, self._sums, self._counts, means, written))
        m = int(written[0])
        last = k0 + (-(k0 + 1)) % self.every + self.every * np.arange(m, dtype=np.int64)  # (k + 1) % every == 0
        variance = np.array([[published_variance(float(v), self.omega0, self.stated_variance) for v in row]
                             for row in means[:, :m, 1]]).reshape(n, m)
        return last, means[:, :m, 0] * self.omega0, variance

    def divergence(self) -> str:
        """Why an axis left its bounds ("" if none did), naming the axis."""
        for i, axis in enumerate(self.axes):
            why = self.members.divergence(i)
            if why:
                return f"axis {axis}: {why}"
        return ""

    def close(self) -> None:
        """End the tabulating thread (its pending blocks are dropped)."""
        self._pool.shutdown(wait=True, cancel_futures=True)
