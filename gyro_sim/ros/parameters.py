"""ROS parameters from the schema: declaration with descriptors, and validated run-time changes."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from gyro_sim.core.parameters import ParameterError, ParameterSpec, Schema, Value


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description, allowed values, range, read-only flag."""
    d = ParameterDescriptor(
        name=spec.name,
        description=spec.description,
        additional_constraints=f"allowed: {spec.allowed}",
        read_only=spec.read_only,
    )
    default = spec.default
    if isinstance(default, float) and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.minimum is None else float(spec.minimum),
            to_value=math.inf if spec.maximum is None else float(spec.maximum))]
    elif isinstance(default, int) and not isinstance(default, bool) and spec.minimum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum),
                                        to_value=int(spec.maximum if spec.maximum is not None else 2**62))]
    return d


ROS_OWN = frozenset({"use_sim_time", "start_type_description_service"})
"""Parameters rclpy declares itself on every node."""


def declare_parameters(node: Node, schema: Schema, group: str) -> dict[str, Value]:
    """Declare the parameters of ``group`` on ``node``; return every schema value, validated.

    Values of other groups keep their defaults.

    Raises:
        ParameterError: naming the first bad parameter and its allowed range.
    """
    declared: list[tuple[str, object]] = []
    for spec in schema.for_group(group):
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except Exception as exc:  # rclpy's type and range exceptions
            raise ParameterError(f"parameter '{spec.name}': {exc}; allowed: {spec.allowed}") from None
        declared.append((spec.name, value))
    # rclpy drops an override nobody declares: a typo in a file or a -p would go unnoticed.
    overrides = getattr(node, "_parameter_overrides", {})
    for name in overrides:
        if name not in schema.specs and name not in ROS_OWN and not name.startswith("qos_overrides."):
            raise ParameterError(f"unknown parameter '{name}'{schema.closest(name)} given to {node.get_name()}")
    return schema.resolve(declared)


class ParameterChanges:
    """Run-time changes over the parameter service: validated when set, applied at a step boundary.

    Args:
        node: The node whose parameters change.
        schema: The schema that validates them one by one.
        check: Validates the node's values with all the accepted changes as a whole (raises
            ParameterError), so that a change that is valid alone but not with the others (a
            correction gain for a law that has no estimates) is refused, not crashed on at the next step.
    """

    def __init__(self, node: Node, schema: Schema, check: Callable[[dict[str, Value]], object]) -> None:
        self._schema = schema
        self._check = check
        self._pending: dict[str, Value] = {}
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: Iterable[Parameter]) -> SetParametersResult:
        params = list(params)
        if any(p.name == "use_sim_time" for p in params):
            return SetParametersResult(successful=False, reason="use_sim_time cannot change during a run: the "
                                       "loop's stamps are its own sim time and its watchdogs run on wall time")
        try:
            checked = self._schema.resolve((p.name, p.value) for p in params if p.name in self._schema.specs)
            changes = {p.name: checked[p.name] for p in params if p.name in self._schema.specs}
            self._check({**self._pending, **changes})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending.update(changes)
        return SetParametersResult(successful=True)

    def take(self) -> dict[str, Value]:
        """The accepted changes since the last call (empty if none)."""
        if not self._pending:
            return {}
        changes, self._pending = self._pending, {}
        return changes
