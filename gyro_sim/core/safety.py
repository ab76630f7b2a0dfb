"""The lines a run stops with when it leaves its safety bounds: one wording for the nodes and the compiled loop.

The plant node stops on |x_k| > ``safety.max_state``, the estimator node on an entry of θ_k beyond
``safety.max_estimate`` (NaN and inf included); ``gyro_simulate`` and ``gyro_characterize`` say the
same line for the same step (``Members.divergence``), which a test compares with the graph's.
"""

from __future__ import annotations

from collections.abc import Iterable

from gyro_sim.core.model import ESTIMATE_NAMES


def state_diverged(step: int, x: Iterable[float], bound: float) -> str:
    """``the state diverged at step k: x = […] (norm bound safety.max_state = …)``."""
    return f"the state diverged at step {step}: x = {[float(v) for v in x]} (norm bound safety.max_state = {bound:g})"


def estimates_diverged(step: int, theta: Iterable[float], bound: float) -> str:
    """``the estimates diverged at step k: {D_xx: …, …} (bound safety.max_estimate = …)``."""
    named = dict(zip(ESTIMATE_NAMES, (float(v) for v in theta), strict=True))
    return f"the estimates diverged at step {step}: {named} (bound safety.max_estimate = {bound:g})"
