"""Compile every kernel of the core once, with the argument types the nodes and the loops use.

``make install`` runs it on the installed copy (``python -m gyro_sim.loop.warmup``), so the
first node or loop of a session loads compiled code from numba's cache (about a second)
instead of compiling it (tens of seconds). Prints what it took and where the cache is.

numba loads a cached kernel at its first call, not at import; a node calls its own
function here (``plant``, ``controller``, ``estimator``) before it takes part in the
lockstep, so that its first step is not slowed by loading.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from gyro_estimator.estimators import ESTIMATORS
from gyro_sim.core.error_signals import ERRORS, error_signals_at
from gyro_sim.core.flicker import FlickerStream
from gyro_sim.core.plant import Propagator
from gyro_sim.core.rate_profile import RateTable
from gyro_sim.core.readout import measured_position, quantised
from gyro_sim.loop.batch import simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.controller import Controller
from gyro_sim.loop.kalman import kalman_filter
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.loop.simulate import simulate


def plant(cfg: LoopConfig) -> None:
    """The plant's per-message kernels, on throw-away objects (with a pick-off or a DAC, theirs too)."""
    propagator = Propagator(cfg.plant, cfg.dt, cfg.substeps)
    propagator.step(cfg.initial_state.copy(), np.zeros(2), 0, 0.5)
    if cfg.readout is not None or cfg.actuator is not None:
        measured_position((0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 2.0, propagator.damping,
                          propagator.stiffness, 0.0, (0.0, 0.0))
        quantised(0.0, 1.0, 2.0)


def controller(cfg: LoopConfig) -> None:
    """The controller's per-message kernels, on a throw-away controller."""
    law = Controller(cfg)
    law.control(0, cfg.initial_state.copy(), np.zeros(9))


def estimator(cfg: LoopConfig) -> None:
    """The estimator's per-message kernels, on a throw-away estimator."""
    x = cfg.initial_state.copy()
    est = kalman_filter(cfg) if cfg.estimator_method == "kalman" else cfg.make_estimator()
    errors = np.empty(ERRORS)
    ref = cfg.reference
    error_signals_at(0, cfg.dt, x, ref.amplitude, ref.frequency, ref.phase, cfg.control_gains.c1, errors)
    est.update(x[:2], x[2:], errors[4:6], None)
    est.update(x[:2], x[2:], errors[4:6], np.zeros(2))
    est.stddev()


Task = tuple[str, str]
"""(law, estimator method) of one loop kind, or ("sine", "") for the time-varying rate's kernels."""


def tasks() -> list[Task]:
    """Every loop kind the nodes and the tools compile, one task each, the longest first.

    Two processes then finish together; the sine rate's kernels, compiled by then, come last.
    """
    pairs = [(law, method) for law in ("abc", "park", "dull") for method in ESTIMATORS
             if method not in ("demodulator", "kalman")]
    longest = [("abc", "least_squares"), ("ftr", "demodulator"), ("abc", "kalman"), ("ftr", "kalman")]
    return [*longest, *(pair for pair in pairs if pair not in longest), ("sine", "")]


def warm(task: Task) -> float:
    """Compile (or load) one task's kernels: a few steps of its loops and its per-message laws; seconds taken."""
    start = time.perf_counter()
    base = SCHEMA.resolve([("horizon", 0.01), ("disturbance.noise_std", 1.0)])
    law, method = task
    if law == "sine":
        sine = LoopConfig.from_values(base | {"rate.profile": "sine", "rate.amplitude": 1.0, "rate.frequency": 10.0})
        simulate(sine)
        Propagator(sine.plant, sine.dt, sine.substeps, RateTable(sine.rate)).step(np.zeros(4), np.zeros(2), 3, 0.5)
        return time.perf_counter() - start
    if method == "kalman":  # behind a pick-off, with a DAC
        measured = LoopConfig.from_values(base | {"law": law, "estimator.method": method,
                                                  "readout.position_noise": 1e-14, "readout.bits": 16,
                                                  "actuator.bits": 16})
        simulate(measured)
        simulate_batch([measured, measured])
        if law == "abc":  # the nodes' pick-off, DAC and filter kernels are the law's own once: one task has them
            plant(measured)
            controller(measured)
            estimator(measured)
            FlickerStream(1e-11, 1e-3, 0).samples(1)  # the front end's flicker (readout.delay_flicker)
        return time.perf_counter() - start
    corrected = law in ("abc", "park")
    cfg = LoopConfig.from_values(base | {"law": law, "estimator.method": method,
                                         "correction.gamma": [100.0 if corrected else 0.0] * 3})
    simulate(cfg)
    simulate_batch([cfg, cfg])
    plant(cfg)
    controller(cfg)
    estimator(cfg)
    return time.perf_counter() - start


def warm_up(workers: int = 1) -> None:
    """Run each per-message law once and a few steps of each loop kind, on ``workers`` processes.

    Each loop kind is its own compiled loop (``law_loop``): on two cores two processes take each a task in
    turn (the kernels both need are compiled twice, once in each, and cached once).
    """
    if workers <= 1:
        for task in tasks():
            warm(task)
        return
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        list(pool.map(warm, tasks()))


def main() -> int:
    """Compile (or load from the cache) and say how long it took."""
    from gyro_sim.core.compiled import CACHE_DIR
    from gyro_sim.core.machine import usable_cores

    workers = min(2, usable_cores())
    start = time.perf_counter()
    warm_up(workers)
    print(f"gyro_loop: compiled core ready in {time.perf_counter() - start:.1f} s on {workers} process"
          f"{'es' if workers > 1 else ''} (numba cache {CACHE_DIR})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
