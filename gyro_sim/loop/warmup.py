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
from gyro_sim.core.plant import Propagator
from gyro_sim.core.rate_profile import RateTable
from gyro_sim.loop.batch import simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.controller import Controller
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.loop.simulate import simulate


def plant(cfg: LoopConfig) -> None:
    """The plant's per-message kernels, on throw-away objects."""
    Propagator(cfg.plant, cfg.dt, cfg.substeps).step(cfg.initial_state.copy(), np.zeros(2), 0, 0.5)


def controller(cfg: LoopConfig) -> None:
    """The controller's per-message kernels, on a throw-away controller."""
    law = Controller(cfg)
    law.control(0, cfg.initial_state.copy(), np.zeros(9))


def estimator(cfg: LoopConfig) -> None:
    """The estimator's per-message kernels, on a throw-away estimator."""
    x = cfg.initial_state.copy()
    est = cfg.make_estimator()
    errors = np.empty(ERRORS)
    ref = cfg.reference
    error_signals_at(0, cfg.dt, x, ref.amplitude, ref.frequency, ref.phase, cfg.control_gains.c1, errors)
    est.update(x[:2], x[2:], errors[4:6], None)
    est.update(x[:2], x[2:], errors[4:6], np.zeros(2))
    est.stddev()


def warm_up() -> None:
    """Run each per-message law once and a few steps of each loop kind."""
    base = SCHEMA.resolve([("horizon", 0.01), ("disturbance.noise_std", 1.0)])
    pairs = [(law, method) for law in ("abc", "park", "dull") for method in ESTIMATORS if method != "demodulator"]
    for law, method in [*pairs, ("ftr", "demodulator")]:
        corrected = law in ("abc", "park")
        cfg = LoopConfig.from_values(base | {"law": law, "estimator.method": method,
                                             "correction.gamma": [100.0 if corrected else 0.0] * 3})
        simulate(cfg)
        simulate_batch([cfg, cfg])
        plant(cfg)
        controller(cfg)
        estimator(cfg)
    sine = LoopConfig.from_values(base | {"rate.profile": "sine", "rate.amplitude": 1.0, "rate.frequency": 10.0})
    simulate(sine)
    Propagator(sine.plant, sine.dt, sine.substeps, RateTable(sine.rate)).step(np.zeros(4), np.zeros(2), 3, 0.5)


def main() -> int:
    """Compile (or load from the cache) and say how long it took."""
    from gyro_sim.core.compiled import CACHE_DIR

    start = time.perf_counter()
    warm_up()
    print(f"gyro_loop: compiled core ready in {time.perf_counter() - start:.1f} s (numba cache {CACHE_DIR})",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
