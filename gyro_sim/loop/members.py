"""N closed loops as the compiled loop's arrays, run chunk by chunk: the single run (N = 1) and the batch.

Members share the control grid, the law, the estimator method, the reference and whether
thermal noise and drift are on (``batch_key``); everything else — the true plant, the rate profile, the
disturbance, the temperature and the seed, the gains, the initial state and estimates — is each
member's own. The data of a chunk (the reference table, each member's draws and true rate) are
tabulated here with numpy; the compiled loop of the law and estimator (``gyro_sim.loop.compiled.law_loop``)
runs the laws on the members' records.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from gyro_estimator.codes import EstimatorCode
from gyro_estimator.demodulator import SUMS, settings_of
from gyro_estimator.estimators import ESTIMATORS
from gyro_estimator.least_squares import OUTPUT_SUMS, PARAMETERS, LeastSquaresState, least_squares_stddev
from gyro_sim.core.actuator import ActuatorStream
from gyro_sim.core.disturbance import DisturbanceStream
from gyro_sim.core.drift import DRIFT_PERIODS, DriftStream
from gyro_sim.core.flicker import FlickerStream
from gyro_sim.core.model import NO_STDDEV, PlantParameters, to_vector
from gyro_sim.core.parameters import as_float
from gyro_sim.core.plant import rk4_matrices
from gyro_sim.core.readout import ReadoutStream, quantiser
from gyro_sim.core.reference import reference_table
from gyro_sim.core.safety import estimates_diverged, state_diverged
from gyro_sim.core.thermal import ThermalStream
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.compiled import (
    METRIC_FIELDS,
    ChunkInputs,
    EstimatorArrays,
    Grid,
    LawArrays,
    PlantArrays,
    RateMeans,
    Recording,
    RunningMetrics,
    law_loop,
)
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.kalman import kalman_state
from gyro_sim.loop.metrics import OMEGA_SETTLING, SETTLING_BAND

CHUNK = 4096
"""Steps per call of ``advance`` (the disturbance is drawn this many steps ahead per member)."""


def batch_key(cfg: LoopConfig) -> tuple[object, ...]:
    """What the members of one batch must share."""
    ref = cfg.reference
    return (cfg.dt, cfg.steps, cfg.substeps, cfg.law.name, cfg.estimator_method, cfg.correction_gains is not None,
            cfg.thermal is not None, cfg.drift is not None, cfg.readout is not None, cfg.least_squares,
            tuple(ref.amplitude), tuple(ref.frequency), tuple(ref.phase))


def actuator_settings(cfg: LoopConfig) -> NDArray[np.float64]:
    """(LSB, 2^(bits−1), σ a period) of ``cfg``'s actuator (``PlantArrays.actuator``; zeros: the exact force)."""
    a = cfg.actuator
    if a is None:
        return np.zeros(3)
    return np.array([a.lsb(cfg.physical), quantiser(a.bits, a.full_scale)[1], a.sigma(cfg.physical, cfg.dt)])


def delay_flicker(cfg: LoopConfig) -> FlickerStream | None:
    """The stream of δτ [s] of ``cfg``'s front end (``readout.delay_flicker``; None: none); the plant node's too."""
    pick = cfg.readout
    if pick is None or pick.delay_flicker <= 0.0:
        return None
    return FlickerStream(pick.delay_flicker, DRIFT_PERIODS * cfg.dt / cfg.physical.omega0, pick.seed)


def recording_of(members: int, steps: int, output_every: int = 1, uncertainty: bool = True) -> Recording:
    """A ``Recording`` of ``steps`` steps for ``members`` (0 steps: a chunk that keeps nothing).

    ``output_every``: least squares' rate output is kept at the steps k with (k + 1) % output_every == 0 (NaN
    at the others; 0: at none). ``uncertainty``: keep the 1σ and the rate output of every step (a bag's);
    without, x, u and θ only (15 of 26 numbers a step: a run's memory is most of its recording's cost).
    """
    if output_every < 0:
        raise ValueError(f"output_every must be 0 (none) or more, not {output_every}")
    kept = steps if uncertainty else 0
    return Recording(np.empty((members, steps, 4)), np.empty((members, steps, 2)),
                     np.empty((members, steps, PARAMETERS)), np.empty((members, kept, PARAMETERS)),
                     np.empty((members, kept, 2)), output_every)


def _stack(values: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    return np.ascontiguousarray(np.stack([np.asarray(v, dtype=np.float64) for v in values]))


class Members:
    """The loops of ``cfgs`` (one ``batch_key``), ready to run.

    Args:
        cfgs: The members' configurations.

    Raises:
        ValueError: if the members do not share a ``batch_key``.
    """

    def __init__(self, cfgs: Sequence[LoopConfig]) -> None:
        keys = {batch_key(c) for c in cfgs}
        if len(keys) != 1:
            raise ValueError(f"a batch shares grid, law, estimator and reference; got {len(keys)} different ones")
        self.cfgs = list(cfgs)
        first = self.cfgs[0]
        self.steps, self.dt, self.count = first.steps, first.dt, len(cfgs)
        n = self.count
        law = first.law
        self.adaptive = law.adaptive
        self.estimator = EstimatorCode(ESTIMATORS[first.estimator_method].code if self.adaptive
                                       else EstimatorCode.NONE)
        self.advance = law_loop(law, self.estimator)
        """The compiled loop of this law and estimator (``law_loop``)."""
        models: list[PlantParameters] = [c.initial_estimate if self.adaptive else c.nominal for c in cfgs]
        pairs = [rk4_matrices(c.plant, c.dt, c.substeps) for c in cfgs]
        self.plant = PlantArrays(
            x=_stack([c.initial_state for c in cfgs]), phi=_stack([p for p, _ in pairs]),
            gamma=_stack([g for _, g in pairs]), rate=np.array([float(c.plant.omega_z) for c in cfgs]),
            damping=_stack([c.plant.damping for c in cfgs]), stiffness=_stack([c.plant.stiffness for c in cfgs]),
            noise_factor=_stack([c.thermal.factor if c.thermal is not None else np.zeros((4, 4)) for c in cfgs]),
            offset=np.zeros(n),  # ΔT [K] of the matrices: 0 until the first step
            drift_coefficients=_stack([c.drift.array if c.drift is not None else np.zeros(3) for c in cfgs]),
            actuator=_stack([actuator_settings(c) for c in cfgs]))
        self.law = LawArrays(c1=_stack([c.control_gains.c1 for c in cfgs]), gains=_stack([law.gains(c) for c in cfgs]),
                             state=_stack([law.initial_state(c) for c in cfgs]), u_prev=np.zeros((n, 2)))
        self.est = EstimatorArrays(
            theta=_stack([np.array(to_vector(m)) for m in models]), stddev=np.full((n, PARAMETERS), NO_STDDEV),
            gamma=_stack([c.adaptation_gains.array for c in cfgs]),
            least_squares=LeastSquaresState.of(models, first.least_squares),
            demodulator=np.zeros((n, SUMS)),
            demodulator_settings=_stack([settings_of(m, first.least_squares) for m in models]),
            kalman=kalman_state(cfgs))
        """θ_k and its 1σ (``NO_STDDEV`` without least squares) per member, and the estimator's arrays."""
        if self.estimator == EstimatorCode.LEAST_SQUARES:
            ls = self.ls
            for i in range(n):
                least_squares_stddev(ls.info[i], ls.rhs[i], ls.theta[i], ls.covariance[i], ls.scalars[i],
                                     ls.settings, self.est.stddev[i])
        self.time_varying = any(c.rate.kind != "constant" for c in cfgs)
        self.streams = [DisturbanceStream(c.disturbance, c.dt) for c in cfgs]
        self.thermal = [ThermalStream(c.thermal.seed) if c.thermal is not None else None for c in cfgs]
        self.noisy = first.thermal is not None  # shared (batch_key)
        self.drift = [DriftStream(c.drift) if c.drift is not None else None for c in cfgs]
        self.drifting = first.drift is not None  # shared (batch_key)
        self.readout = [ReadoutStream(c.readout.seed) if c.readout is not None else None for c in cfgs]
        self.measured = first.readout is not None  # shared (batch_key)
        self.flicker = [delay_flicker(c) for c in cfgs]
        self.flickering = any(f is not None for f in self.flicker)
        """A member's front end has a 1/f delay mismatch: the chunk's readout gets a third column, ω0·δτ_k."""
        self.drives = [ActuatorStream(c.actuator.seed) if c.actuator is not None and c.actuator.noise > 0.0 else None
                       for c in cfgs]
        self.driven = any(d is not None for d in self.drives)
        ref = first.reference
        self.reference = (ref.amplitude, ref.frequency, ref.phase)
        values = np.zeros((n, len(METRIC_FIELDS)))
        for name in ("outside_x", "outside_y", "omega_outside", "diverged_at"):
            values[:, METRIC_FIELDS.index(name)] = -1.0
        last = np.array([self.steps - 1], dtype=np.int64)
        self.final_rate = np.array([float(c.rate.at_periods(last)[0]) if c.rate.kind != "constant"
                                    else float(c.plant.omega_z) for c in cfgs])
        """Ω_z in the last period, per member."""
        self.running = RunningMetrics(
            values=values, tail_start=3 * self.steps // 4, band=SETTLING_BAND,
            omega_band=OMEGA_SETTLING * np.abs(self.final_rate),
            omega_true=np.array([float(c.plant.omega_z) for c in cfgs]),
            max_state=min(as_float(c.values["safety.max_state"]) for c in cfgs),
            max_estimate=min(as_float(c.values["safety.max_estimate"]) for c in cfgs),
            final_theta=self.est.theta.copy(), final_stddev=self.est.stddev.copy())
        self.k = 0
        """The next step to run."""
        self.recording: Recording | None = None
        """Every step of a ``run(record=True)``."""

    def run(self, record: bool = False, chunk: int = CHUNK, mean_every: int = 0,
            on_chunk: Callable[[int, NDArray[np.float64]], None] | None = None,
            recording: Recording | None = None, prefetch: bool = False, until_diverged: bool = False,
            output_every: int = 1, uncertainty: bool = True) -> None:
        """Run every member to the end of the horizon.

        Args:
            record: Keep x_k, u_k, θ_k and 1σ of every step in ``recording`` (memory N × steps).
            chunk: Steps per call of the compiled loop.
            mean_every: If > 0, the rate output every ``mean_every`` steps is passed to ``on_chunk``
                (non-dimensional, shape (N, samples in the chunk, 2): the rate and its 1σ, ``NO_STDDEV`` if
                none): least squares' output at each interval's last step, the gradient law's Ω̂_z averaged
                over the interval (what 'imu' publishes).
            on_chunk: Called after each chunk with the steps done and the chunk's samples.
            recording: Where ``record`` writes (allocated if None; see ``self.recording``).
            prefetch: Tabulate the next chunk's inputs (the reference, the draws, the true rate) in a second
                thread while this one runs (the reference's sin/cos alone take longer than the laws).
            until_diverged: Stop after the chunk in which the last member diverged (``diverged_at``), as the
                graph stops; the steps after it are not run (nor recorded).
            output_every: With ``record``, least squares' rate output (five fits, ~5× its update a step) is
                computed and kept at the steps k with (k + 1) % output_every == 0 only, NaN at the others: a
                bag keeps one an ``imu`` interval (``cfg.imu_periods``); 0: at none, and its sums are not
                kept either (unless ``mean_every``). Ignored if ``recording`` is given (its own
                ``output_every``).
            uncertainty: With ``record``, keep the 1σ and the rate output of every step (what a bag holds);
                False: x, u and θ only, the last step's 1σ in the trajectory's ``final_stddev``.
        """
        n, steps = self.count, self.steps
        if record and recording is None:
            recording = recording_of(n, steps, output_every, uncertainty)
        self.recording = recording
        omega_sum, omega_count = np.zeros(n), np.zeros(n, dtype=np.int64)
        means = np.empty((n, chunk // mean_every + 1 if mean_every > 0 else 0, 2))
        # the loop writes a whole run's arrays in place: no chunk buffer, no copies
        outs = recording if record and recording is not None else recording_of(n, 0)
        # runs without a rate output skip its sums
        estimator = self.est if (record and outs.output_every > 0) or mean_every > 0 else self.est._replace(
            least_squares=self.ls._replace(out_sums=np.zeros((n, 0, *OUTPUT_SUMS[1:]))))

        def prepared(k0: int, k1: int) -> ChunkInputs:
            # The recording's pages of the chunk are touched here, on the prefetch thread: a fresh process's
            # first touch of 166 MB took 11–490 ms on this VM (numpy asks for huge pages, which the kernel may
            # compact memory for), more than the loop's own stores.
            for part in outs.arrays if outs.state.shape[1] > 0 else ():
                part[:, k0:k1] = 0.0
            return self.chunk_inputs(k0, k1)

        pool = ThreadPoolExecutor(1) if prefetch else None
        try:
            upcoming = pool.submit(prepared, self.k, min(self.k + chunk, steps)) if pool is not None else None
            while self.k < steps:
                k0, k1 = self.k, min(self.k + chunk, steps)
                if pool is not None and upcoming is not None:
                    inputs = upcoming.result()
                    upcoming = pool.submit(prepared, k1, min(k1 + chunk, steps)) if k1 < steps else None
                else:
                    inputs = self.chunk_inputs(k0, k1)
                written = np.zeros(n, dtype=np.int64)
                self.run_chunk(inputs, k1, outs, RateMeans(mean_every, omega_sum, omega_count, means, written),
                               estimator)
                if on_chunk is not None:
                    on_chunk(k1, means[:, :int(written.max())] if mean_every > 0 else means[:, :0])
                if until_diverged and bool((self.metric("diverged_at") >= 0).all()):
                    break
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)

    def run_chunk(self, inputs: ChunkInputs, k1: int, outs: Recording, means: RateMeans,
                  estimator: EstimatorArrays | None = None) -> None:
        """Run steps ``k`` … k1 − 1 on ``inputs`` (``chunk_inputs(k, k1)``): one call of the compiled loop.

        ``outs`` keeps the chunk's steps (arrays of length 0: none); ``means`` takes the rate output's samples
        and carries its interval's sums to the next chunk; ``estimator`` defaults to ``self.est``.
        """
        self.advance(Grid(self.k, k1, self.steps, self.dt, self.cfgs[0].substeps), self.plant, self.law,
                     self.est if estimator is None else estimator, inputs, outs, self.running, means)
        self.k = k1

    @property
    def ls(self) -> LeastSquaresState:
        """Least squares' arrays (used when the estimator is least squares)."""
        return self.est.least_squares

    @property
    def x(self) -> NDArray[np.float64]:
        """Each member's state x_k (after a run: x_N), (N, 4)."""
        return self.plant.x

    @property
    def theta(self) -> NDArray[np.float64]:
        """Each member's θ_k, (N, 9)."""
        return self.est.theta

    @property
    def final_theta(self) -> NDArray[np.float64]:
        """Each member's θ of the last step, (N, 9)."""
        return self.running.final_theta

    def chunk_inputs(self, k0: int, k1: int) -> ChunkInputs:
        """The data of steps k0 … k1 − 1 (called in the order of the chunks: the draws are streams)."""
        d, thermal, offsets, rates = self._draws(k0, k1)
        readout = np.empty((self.count, k1 - k0 if self.measured else 0, 2))
        for stream, rows in zip(self.readout, readout, strict=True):
            if stream is not None:
                stream.block_into(k0, k1, rows)
        if self.flickering:
            readout = np.concatenate([readout, np.zeros((self.count, k1 - k0, 1))], axis=2)
            for flicker, rows, c in zip(self.flicker, readout, self.cfgs, strict=True):
                if flicker is not None:
                    delay = np.empty(k1 - k0)
                    flicker.block_into(k0, k1, delay)
                    rows[:, 2] = c.physical.omega0 * delay
        drive = np.zeros((self.count, k1 - k0 if self.driven else 0, 2))  # a member without: n = 0, F = u
        for drives, rows in zip(self.drives, drive, strict=True):
            if drives is not None:
                drives.block_into(k0, k1, rows)
        return ChunkInputs(self._reference(k0, k1), rates, d, thermal, offsets, readout, drive)

    def _reference(self, k0: int, k1: int) -> NDArray[np.float64]:
        """(q_d, q̇_d, q̈_d) at t_k for k = k0 … k1 − 1, shape (k1 − k0, 6)."""
        table: NDArray[np.float64] = reference_table(*self.reference,
                                                     np.multiply(np.arange(k0, k1), self.dt, dtype=np.float64))
        return table

    def _draws(self, k0: int, k1: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                                 NDArray[np.float64]]:
        """Each member's d_k, z_k (thermal noise), ΔT_k (drift) and Ω_z(t_k) (if time-varying), k = k0 … k1 − 1."""
        ks = np.arange(k0, k1, dtype=np.int64)
        d = np.empty((self.count, k1 - k0, 2))
        for stream, rows in zip(self.streams, d, strict=True):
            stream.block_into(k0, k1, rows)
        z = np.empty((self.count, k1 - k0 if self.noisy else 0, 4))
        for thermal, rows in zip(self.thermal, z, strict=True):
            if thermal is not None:
                thermal.block_into(k0, k1, rows)
        rates = (_stack([c.rate.at_periods(ks) if c.rate.kind != "constant" else np.full(len(ks), r)
                         for c, r in zip(self.cfgs, self.running.omega_true, strict=True)])
                 if self.time_varying else np.empty((self.count, 0)))
        offsets = np.empty((self.count, k1 - k0 if self.drifting else 0))
        for drift, row in zip(self.drift, offsets, strict=True):
            if drift is not None:
                drift.block_into(k0, k1, row)
        return d, z, offsets, rates

    def trajectories(self) -> list[Trajectory]:
        """Each member's recorded trajectory (after ``run(record=True)``), as ``simulate`` returns it."""
        rec = self.recording
        if rec is None:
            raise ValueError("the trajectories need run(record=True) first")
        times = np.arange(self.steps, dtype=np.float64) * self.dt
        out = []
        for i in range(self.count):
            est = rec.estimates[i] if self.adaptive else None
            sd = rec.stddev[i] if self.adaptive and rec.stddev.shape[1] else None
            output = rec.output[i] if self.adaptive and rec.output.shape[1] else None
            final_sd = self.running.final_stddev[i].copy() if self.adaptive and sd is None else None
            out.append(Trajectory(times, rec.state[i], rec.control[i], est, self.x[i].copy(), sd, output, final_sd))
        return out

    def divergence(self, i: int = 0) -> str:
        """Why member ``i`` left its bounds, in the line the graph's plant or estimator node stops with ("" if not).

        At ``diverged_at``; after ``run(record=True)`` the line names x or θ at that step, as the node's does.
        """
        at = int(self.metric("diverged_at")[i])
        if at < 0:
            return ""
        max_state, max_estimate = self.running.max_state, self.running.max_estimate
        rec = self.recording
        if rec is None:
            return (f"the run diverged at step {at}: the state left safety.max_state = {max_state:g} or an estimate "
                    f"safety.max_estimate = {max_estimate:g} (or either was not finite)")
        x = rec.state[i, at]
        with np.errstate(over="ignore", invalid="ignore"):  # |x| of 1e305 is inf: diverged
            norm = float(np.sqrt(x @ x))
        if not norm <= max_state:
            return state_diverged(at, x, max_state)
        return estimates_diverged(at, rec.estimates[i, at], max_estimate)

    def metric(self, name: str) -> NDArray[np.float64]:
        """One column of the running metrics (``METRIC_FIELDS``)."""
        return self.running.values[:, METRIC_FIELDS.index(name)]

