"""The closed loop for N members at once: the Monte Carlo core.

Members of one batch share the control grid, the law, the estimator method and the
reference (``batch_key``); everything else — the true plant, the rate profile, the
disturbance and its seed, the gains, the initial state and estimates — is each member's
own. The laws, the adaptive laws and the plant step are the single loop's functions
(they take a leading batch axis, see ``gyro_sim.core.model.matvec``), called in
``simulate``'s order, so every member's trajectory equals its single run bit for bit
(``test/test_batch.py``). Trajectories are reduced to metrics while they run
(``RunningMetrics``): memory is O(N × block), not O(N × steps).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gyro_controller.laws import ControlGains
from gyro_estimator.adaptive import AdaptationGains
from gyro_estimator.estimators import ESTIMATORS
from gyro_sim.core.disturbance import DisturbanceStream
from gyro_sim.core.error_signals import tracking_errors
from gyro_sim.core.model import ESTIMATE_NAMES, NO_STDDEV, PlantParameters, Vector, to_vector
from gyro_sim.core.parameters import as_float
from gyro_sim.core.plant import Propagator
from gyro_sim.core.reference import ReferenceTable
from gyro_sim.core.trajectory import Trajectory
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.controller import Controller
from gyro_sim.loop.metrics import OMEGA_SETTLING, SETTLING_BAND

BLOCK = 4096
"""Steps of disturbance drawn at a time per member."""

METRICS: dict[str, str] = {
    "rms_e1_x": "RMS of e1_x over the whole run (units of q0)",
    "rms_e1_y": "RMS of e1_y over the whole run",
    "rms_e1_last_quarter_x": "RMS of e1_x over the last quarter",
    "rms_e1_last_quarter_y": "RMS of e1_y over the last quarter",
    "max_e1_x": "max |e1_x| over the whole run",
    "max_e1_y": "max |e1_y| over the whole run",
    "settling_time_x": f"first time after which |e1_x| < {SETTLING_BAND:g} (non-dim.; NaN: never)",
    "settling_time_y": f"first time after which |e1_y| < {SETTLING_BAND:g}",
    "peak_u_x": "max |u_x| (non-dimensional force)",
    "peak_u_y": "max |u_y|",
    "omega_estimate_rad_s": "final Omega^_z [rad/s]",
    "omega_error_rad_s": "final Omega^_z - Omega_z [rad/s]",
    "omega_error_rel": "final (Omega^_z - Omega_z)/|Omega_z|",
    "omega_settling_time": f"first time after which |Omega^_z - Omega_z(t)| < {OMEGA_SETTLING:g} |Omega_z| "
                           "(NaN: never)",
    "k_error_max_rel": "largest |K^ - K|/|K| over K_xx, K_xy, K_yy at the end",
    "d_error_max_rel": "largest |D^ - D|/|D| over D_xx, D_xy, D_yy at the end",
    "diverged": "1 if the state left safety.max_state or became non-finite",
    "diverged_at": "time of that (non-dimensional; NaN if it did not)",
}
"""Per-member metrics, name → meaning; adaptive-only ones are NaN for the dull law."""


def batch_key(cfg: LoopConfig) -> tuple[object, ...]:
    """What the members of one batch must share."""
    ref = cfg.reference
    return (cfg.dt, cfg.steps, cfg.substeps, cfg.law.name, cfg.estimator_method, cfg.correction_gains is not None,
            cfg.least_squares, tuple(ref.amplitude), tuple(ref.frequency), tuple(ref.phase))


def stack_plants(plants: Sequence[PlantParameters]) -> PlantParameters:
    """N plants (or estimates) as one batch: matrices (N, 2, 2), Ω_z (N,)."""
    return PlantParameters(np.stack([p.damping for p in plants]), np.stack([p.stiffness for p in plants]),
                           np.array([float(p.omega_z) for p in plants]))


def _stack_gains(gains: Sequence[AdaptationGains]) -> AdaptationGains:
    def column(name: str) -> NDArray[np.float64]:
        return np.array([float(getattr(g, name)) for g in gains])

    return AdaptationGains(column("gamma_d")[:, None, None], column("gamma_k")[:, None, None],
                           column("gamma_omega"))


class RunningMetrics:
    """The members' metrics, taken in one step at a time (the trajectory is not kept).

    Definitions as ``gyro_sim.loop.metrics.summarize``'s (whole run, last quarter =
    steps from 3N/4 on, settling bands), except that Ω̂ settles against Ω_z(t_k).
    """

    def __init__(self, members: int, steps: int, dt: float, max_state: float) -> None:
        self._steps, self._dt, self._max_state = steps, dt, max_state
        self._tail = 3 * steps // 4
        self._sum = np.zeros((members, 2))
        self._tail_sum = np.zeros((members, 2))
        self._max = np.zeros((members, 2))
        self._outside = np.full((members, 2), -1)
        self._peak_u = np.zeros((members, 2))
        self._omega_outside = np.full(members, -1)
        self.diverged_at = np.full(members, -1)

    def add(self, k: int, x: Vector, e1: Vector, u: Vector, omega_error: Vector | None, omega_band: Vector) -> None:
        """Step k: state x_k, e1_k, u_k and Ω̂_k − Ω_z(t_k) (None for the dull law)."""
        sq = e1 * e1
        self._sum += sq
        if k >= self._tail:
            self._tail_sum += sq
        a = np.abs(e1)
        np.maximum(self._max, a, out=self._max)
        self._outside[a >= SETTLING_BAND] = k
        np.maximum(self._peak_u, np.abs(u), out=self._peak_u)
        if omega_error is not None:
            self._omega_outside[np.abs(omega_error) >= omega_band] = k
        bad = ~(np.sqrt(np.sum(x * x, axis=1)) <= self._max_state) & (self.diverged_at < 0)
        if bad.any():
            self.diverged_at[bad] = k

    def settling(self, last_outside: NDArray[np.int_]) -> NDArray[np.float64]:
        """First time after the last step outside the band: 0 if never outside, NaN if outside at the end."""
        t = (last_outside + 1).astype(np.float64) * self._dt
        return np.where(last_outside == self._steps - 1, np.nan, t)

    def result(self) -> dict[str, NDArray[np.float64]]:
        """The metrics of ``METRICS`` that come from the running sums (the estimate errors are the caller's)."""
        n, tail = self._steps, self._steps - self._tail
        rms, rms_tail = np.sqrt(self._sum / n), np.sqrt(self._tail_sum / tail)
        settle = self.settling(self._outside)
        diverged = self.diverged_at >= 0
        out = {"rms_e1_x": rms[:, 0], "rms_e1_y": rms[:, 1],
               "rms_e1_last_quarter_x": rms_tail[:, 0], "rms_e1_last_quarter_y": rms_tail[:, 1],
               "max_e1_x": self._max[:, 0], "max_e1_y": self._max[:, 1],
               "settling_time_x": settle[:, 0], "settling_time_y": settle[:, 1],
               "peak_u_x": self._peak_u[:, 0], "peak_u_y": self._peak_u[:, 1],
               "omega_settling_time": self.settling(self._omega_outside),
               "diverged": diverged.astype(np.float64),
               "diverged_at": np.where(diverged, self.diverged_at * self._dt, np.nan)}
        for name, value in out.items():  # a diverged member's sums mean nothing
            if name not in ("diverged", "diverged_at"):
                value[diverged] = np.nan
        return out


@dataclass(frozen=True)
class BatchResult:
    """What ``simulate_batch`` returns.

    Attributes:
        metrics: ``METRICS`` name → one value per member.
        trajectories: Each member's trajectory, if recorded (``record=True``), else None.
    """

    metrics: dict[str, NDArray[np.float64]]
    trajectories: list[Trajectory] | None


def simulate_batch(cfgs: Sequence[LoopConfig], record: bool = False,
                   progress: Callable[[int], None] | None = None) -> BatchResult:
    """Run the closed loops of ``cfgs`` (one ``batch_key``) side by side.

    Args:
        cfgs: The members' configurations.
        record: Keep every member's trajectory (memory N × steps; for tests and re-runs).
        progress: Called with the number of steps done, every ``BLOCK`` steps.

    Returns:
        Per-member metrics (and trajectories if asked).

    Raises:
        ValueError: if the members do not share a ``batch_key``.
    """
    keys = {batch_key(c) for c in cfgs}
    if len(keys) != 1:
        raise ValueError(f"a batch shares grid, law, estimator and reference; got {len(keys)} different ones")
    first = cfgs[0]
    n, dt, members = first.steps, first.dt, len(cfgs)
    rates = [c.true_rates() for c in cfgs]
    rate_table = (None if all(r is None for r in rates) else
                  np.stack([np.full(n, float(c.plant.omega_z)) if r is None else r for c, r in zip(cfgs, rates,
                                                                                                strict=True)]))
    prop = Propagator(stack_plants([c.plant for c in cfgs]), dt, first.substeps, rate_table)
    streams = [DisturbanceStream(c.disturbance, dt) for c in cfgs]
    x = np.stack([c.initial_state for c in cfgs])
    gains = ControlGains(np.stack([c.control_gains.c1 for c in cfgs]), np.stack([c.control_gains.c2 for c in cfgs]),
                         np.array([[float(c.control_gains.rho)] for c in cfgs]),
                         np.array([[float(c.control_gains.boundary_layer)] for c in cfgs]))
    correction = (None if first.correction_gains is None else
                  _stack_gains([c.correction_gains for c in cfgs if c.correction_gains is not None]))
    adaptive = first.law.adaptive
    model = stack_plants([c.initial_estimate if adaptive else c.nominal for c in cfgs])
    estimator = (ESTIMATORS[first.estimator_method].create(
        model, _stack_gains([c.adaptation_gains for c in cfgs]), first.least_squares, dt) if adaptive else None)
    reference = ReferenceTable(first.reference, dt)
    controller = Controller(first.law, dt)
    true_final = np.array([to_vector(c.plant) for c in cfgs])
    omega_now = np.array([float(c.plant.omega_z) for c in cfgs])
    omega_band = OMEGA_SETTLING * np.abs(rate_table[:, -1] if rate_table is not None else omega_now)
    running = RunningMetrics(members, n, dt, min(as_float(c.values["safety.max_state"]) for c in cfgs))
    traces = _Traces(members, n, adaptive) if record else None
    u_prev: Vector | None = None
    d = np.empty((members, 0, 2))
    start = 0
    final_model = model
    with np.errstate(all="ignore"):  # a diverging member overflows; it is flagged, the others go on
        for k in range(n):
            if k - start >= d.shape[1]:
                start = k
                d = np.stack([s.block(k, min(k + BLOCK, n)) for s in streams])
                if progress is not None and k:
                    progress(k)
            q, dq = x[:, :2], x[:, 2:]
            err = tracking_errors(q, dq, reference.at_step(k), gains.c1)
            u = controller.control(q, dq, err, model, gains, correction)
            if rate_table is not None:
                omega_now = rate_table[:, k]
            running.add(k, x, err.e1, u, model.omega_z - omega_now if adaptive else None, omega_band)
            if traces is not None:
                traces.add(k, x, u, model)
            final_model = model
            if estimator is not None:
                estimator.update(q, dq, err.e2, u_prev)
                model = estimator.estimate()
            u_prev = u
            x = prop.step(x, u + d[:, k - start], k)
    if progress is not None:
        progress(n)
    metrics = running.result()
    metrics.update(_estimate_errors(final_model, true_final, omega_now, first.physical.omega0, adaptive,
                                    metrics["diverged"] > 0))
    times = np.arange(n, dtype=np.float64) * dt
    return BatchResult(metrics, None if traces is None else traces.trajectories(times, x))


def _estimate_errors(model: PlantParameters, true: NDArray[np.float64], omega: Vector, omega0: float,
                     adaptive: bool, diverged: NDArray[np.bool_]) -> dict[str, NDArray[np.float64]]:
    """Final Ω̂, K̂, D̂ against the truth (NaN for the dull law and diverged members)."""
    members = len(true)
    if not adaptive:
        nan = np.full(members, np.nan)
        return {name: nan.copy() for name in ("omega_estimate_rad_s", "omega_error_rad_s", "omega_error_rel",
                                              "k_error_max_rel", "d_error_max_rel")}
    est = np.stack([model.damping[:, 0, 0], model.damping[:, 0, 1], model.damping[:, 1, 1],
                    model.stiffness[:, 0, 0], model.stiffness[:, 0, 1], model.stiffness[:, 1, 1]], axis=1)
    rel = np.abs(est - true[:, :6]) / np.abs(true[:, :6])
    omega_hat = np.asarray(model.omega_z, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        omega_rel = np.where(omega != 0.0, (omega_hat - omega) / np.abs(omega), np.nan)
    out = {"omega_estimate_rad_s": omega_hat * omega0, "omega_error_rad_s": (omega_hat - omega) * omega0,
           "omega_error_rel": omega_rel, "k_error_max_rel": rel[:, 3:].max(axis=1),
           "d_error_max_rel": rel[:, :3].max(axis=1)}
    for value in out.values():
        value[diverged] = np.nan
    return out


class _Traces:
    """Every member's state, control and estimates, as ``simulate`` records them."""

    def __init__(self, members: int, steps: int, adaptive: bool) -> None:
        self.state = np.empty((members, steps, 4))
        self.control = np.empty((members, steps, 2))
        self.estimates = np.empty((members, steps, len(ESTIMATE_NAMES))) if adaptive else None

    def add(self, k: int, x: Vector, u: Vector, model: PlantParameters) -> None:
        self.state[:, k], self.control[:, k] = x, u
        if self.estimates is not None:
            m = model
            omega = np.broadcast_to(np.asarray(m.omega_z, dtype=np.float64), (len(x),))
            self.estimates[:, k, :7] = np.stack(
                [m.damping[..., 0, 0], m.damping[..., 0, 1], m.damping[..., 1, 1], m.stiffness[..., 0, 0],
                 m.stiffness[..., 0, 1], m.stiffness[..., 1, 1], omega], axis=-1)
            self.estimates[:, k, 7:] = 0.0 if m.disturbance is None else m.disturbance

    def trajectories(self, times: NDArray[np.float64], final: Vector) -> list[Trajectory]:
        out = []
        for i in range(len(self.state)):
            est = None if self.estimates is None else self.estimates[i]
            sd = None if est is None else np.full(est.shape, NO_STDDEV)
            out.append(Trajectory(times, self.state[i], self.control[i], est, final[i], sd))
        return out
