"""The one parameter schema of the loop: every node's declarations, gathered; laws added to it."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from gyro_controller.laws import CONTROL_LAWS, ControlLaw
from gyro_controller.parameters import CONTROLLER_PARAMETERS, law_spec
from gyro_estimator.parameters import ESTIMATOR_PARAMETERS
from gyro_sim.core.parameters import CORE_PARAMETERS, GYRO_PARAMETERS, Schema

SCHEMA = Schema(CORE_PARAMETERS, CONTROLLER_PARAMETERS, ESTIMATOR_PARAMETERS, GYRO_PARAMETERS)
"""Every parameter of every gyro_loop node, in the order the README lists them."""


def add_law(law: ControlLaw) -> None:
    """Make ``law`` a value of the ``law`` parameter: in ``CONTROL_LAWS``, its specs in ``SCHEMA``.

    Every part of this process then runs it: ``gyro_simulate``'s loop, the batch, the nodes of an
    in-process graph (``gyro_sim.graph``). A node in another process needs the same call at its start.

    Raises:
        ValueError: if the name or one of its parameters is taken.
    """
    if law.name in CONTROL_LAWS:
        raise ValueError(f"law '{law.name}' exists already")
    SCHEMA.add(law.parameters)
    CONTROL_LAWS[law.name] = law
    SCHEMA.replace(law_spec())


def remove_law(name: str) -> None:
    """Undo ``add_law``."""
    law = CONTROL_LAWS.pop(name)
    SCHEMA.remove(s.name for s in law.parameters)
    SCHEMA.replace(law_spec())


@contextmanager
def law_added(law: ControlLaw) -> Iterator[ControlLaw]:
    """``add_law`` for the duration of a ``with`` block (tests, notebooks)."""
    add_law(law)
    try:
        yield law
    finally:
        remove_law(law.name)
