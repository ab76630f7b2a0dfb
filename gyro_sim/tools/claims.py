"""A claim of the paper and the criterion that decides it: one bound gives both the verdict and its sentence."""

from __future__ import annotations

from dataclasses import dataclass

from gyro_sim.core.parameters import as_float
from gyro_sim.loop.config import LoopConfig


def with_values(template: str, step: float, step_time: float, rho: float) -> str:
    """``template`` with ``{step}`` (the disturbance step's largest component), ``{step_time}`` and ``{rho}``."""
    return template.format(step=f"{step:g}", step_time=f"{step_time:g}", rho=f"{rho:g}")


def with_run_values(template: str, cfg: LoopConfig) -> str:
    """``with_values`` from a run's configuration (a bag's, in the report)."""
    d = cfg.disturbance
    return with_values(template, max(abs(a) for a in d.step_amplitude), d.step_time, as_float(cfg.values["robust.rho"]))


@dataclass(frozen=True)
class Criterion:
    """A measured value against a bound made from the run's own configuration.

    Attributes:
        measured: What ``value`` is, in words ("RMS of the final Ω̂ error").
        value: The number, in ``unit``.
        bound: Its bound, in ``unit``.
        bound_text: How the bound is made, in words ("5 % of the true rate, 10 rad/s").
        unit: Appended to the numbers (" rad/s"), or "".
        below: True if the claim holds when ``value < bound``, False when ``value > bound``.
    """

    measured: str
    value: float
    bound: float
    bound_text: str
    unit: str = ""
    below: bool = True

    @property
    def holds(self) -> bool:
        """The verdict (NaN never holds)."""
        return bool(self.value < self.bound) if self.below else bool(self.value > self.bound)

    def sentence(self) -> str:
        """``RMS of the final Ω̂ error 0.12 rad/s; criterion < 0.5 rad/s (5 % of the true rate, 10 rad/s).``."""
        return (f"{self.measured} {self.value:.3g}{self.unit}; criterion {'<' if self.below else '>'} "
                f"{self.bound:.3g}{self.unit} ({self.bound_text}).")


@dataclass(frozen=True)
class Claim:
    """A claim of the paper, checked against the study's numbers."""

    text: str
    holds: bool | None  # None: the runs cannot decide it (e.g. the horizon ends before the step)
    evidence: str

    @classmethod
    def decided(cls, text: str, criterion: Criterion, more: str = "") -> Claim:
        """The claim ``text`` decided by ``criterion``, whose sentence opens the evidence (then ``more``)."""
        return cls(text, criterion.holds, f"{criterion.sentence()} {more}".rstrip())

    @property
    def verdict(self) -> str:
        """``holds``, ``does not hold`` or ``not assessed``."""
        return "not assessed" if self.holds is None else "holds" if self.holds else "does not hold"
