"""The loop's ROS parameters: one schema for the nodes, the YAML files and the pure loop.

Each node declares the parameters of its own group and of ``shared`` from
``SCHEMA``; the pure loop reads the same YAML through ``load_parameters`` and
checks values with the same ``check_value``, so a file the graph rejects is
rejected by the loop too, with the same message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

Value = bool | int | float | str | list[float]


class ParameterError(ValueError):
    """A parameter value that is malformed or out of its allowed range."""


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one parameter.

    Attributes:
        name: Dotted parameter name.
        group: ``shared`` (every loop node, from the ``/**`` block) or a node group.
        default: Default value; its Python type fixes the ROS type.
        description: Meaning and unit.
        minimum: Smallest allowed value (elementwise for arrays), or None.
        maximum: Largest allowed value, or None.
        open_minimum: True if ``minimum`` itself is excluded.
        length: Required array length, for arrays.
        matrix: ``symmetric_pd`` for a 2×2 gain or plant matrix stored row-major.
        choices: Allowed strings.
        read_only: True where a change mid-run makes no sense.
    """

    name: str
    group: str
    default: Value
    description: str
    minimum: float | None = None
    maximum: float | None = None
    open_minimum: bool = False
    length: int | None = None
    matrix: str | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    @property
    def allowed(self) -> str:
        """Human-readable statement of the allowed values."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        if self.length is not None:
            parts.append(f"{self.length} finite doubles")
        lo = "" if self.minimum is None else f"{'>' if self.open_minimum else '>='} {self.minimum:g}"
        hi = "" if self.maximum is None else f"<= {self.maximum:g}"
        if lo or hi:
            parts.append(" and ".join(p for p in (lo, hi) if p))
        if self.matrix == "symmetric_pd":
            parts.append("a symmetric positive definite 2x2 matrix, row-major")
        if not parts:
            parts.append(type(self.default).__name__)
        return ", ".join(parts)


def _pd(name: str, group: str, description: str, diag: float = 20.0, read_only: bool = True) -> ParameterSpec:
    return ParameterSpec(name, group, [diag, 0.0, 0.0, diag], description, length=4,
                         matrix="symmetric_pd", read_only=read_only)


SCHEMA: tuple[ParameterSpec, ...] = (
    # Shared by every node of the loop (the ``/**`` block).
    ParameterSpec("dt", "shared", 0.001, "control period h (non-dimensional time; 1 = 1/omega0)",
                  minimum=0.0, open_minimum=True, maximum=1.0),
    ParameterSpec("horizon", "shared", 40.0, "run length T (non-dimensional time); steps = T/dt",
                  minimum=0.0, open_minimum=True, maximum=1e6),
    ParameterSpec("reference.amplitude", "shared", [1.0, 1.0], "[A1, A2] of q_d (units of q0)", length=2,
                  minimum=0.0),
    ParameterSpec("reference.frequency", "shared", [6.17, 5.11], "[w1, w2] of q_d (units of omega0)",
                  length=2, minimum=0.0),
    ParameterSpec("reference.phase", "shared", [0.0, 0.0], "[phi1, phi2] of q_d [rad]", length=2),
    _pd("gains.c1", "shared", "c1 of the virtual control alpha1 (Park's lambda), row-major 2x2"),
    ParameterSpec("physical.mass", "shared", 1.8e-7, "proof mass m [kg]", minimum=0.0, open_minimum=True),
    ParameterSpec("physical.k_xx", "shared", 63.955, "spring k_xx [N/m]", minimum=0.0, open_minimum=True),
    ParameterSpec("physical.k_yy", "shared", 95.92, "spring k_yy [N/m]", minimum=0.0, open_minimum=True),
    ParameterSpec("physical.k_xy", "shared", 12.776, "coupling spring k_xy [N/m]"),
    ParameterSpec("physical.d_xx", "shared", 1.8e-6, "damping d_xx [N s/m]", minimum=0.0),
    ParameterSpec("physical.d_yy", "shared", 1.8e-6, "damping d_yy [N s/m]", minimum=0.0),
    ParameterSpec("physical.d_xy", "shared", 3.6e-7, "coupling damping d_xy [N s/m]"),
    ParameterSpec("physical.q0", "shared", 1e-6, "reference length q0 [m]", minimum=0.0, open_minimum=True),
    ParameterSpec("physical.omega0", "shared", 1000.0, "reference frequency omega0 [rad/s]",
                  minimum=0.0, open_minimum=True),
    ParameterSpec("physical.omega_z", "shared", 10.0, "true angular rate Omega_z [rad/s]"),
    ParameterSpec("lockstep.timeout", "shared", 10.0,
                  "wall time [s] a node waits for the next message of the lockstep before it fails",
                  minimum=0.0, open_minimum=True, read_only=False),
    ParameterSpec("lockstep.startup_timeout", "shared", 30.0,
                  "wall time [s] to wait for the peers to appear", minimum=0.0, open_minimum=True),
    ParameterSpec("safety.max_state", "shared", 1e6,
                  "the run stops if the state norm |[x, y, dx/dt, dy/dt]| exceeds this (non-dimensional)",
                  minimum=0.0, open_minimum=True, read_only=False),
    ParameterSpec("safety.max_estimate", "shared", 1e9,
                  "the run stops if an entry of D^, K^ or Omega^_z exceeds this in magnitude",
                  minimum=0.0, open_minimum=True, read_only=False),
    # Plant.
    ParameterSpec("variation.spring", "plant", 0.2, "relative change of k_xx, k_yy in the true plant",
                  minimum=-0.9, maximum=10.0),
    ParameterSpec("variation.damping", "plant", 0.2, "relative change of d_xx, d_yy in the true plant",
                  minimum=-0.9, maximum=10.0),
    ParameterSpec("variation.coupling", "plant", 0.2, "relative change of k_xy, d_xy in the true plant",
                  minimum=-10.0, maximum=10.0),
    ParameterSpec("initial.position", "plant", [0.0, 0.0], "q(0) (units of q0)", length=2),
    ParameterSpec("initial.velocity", "plant", [0.0, 0.0], "dq/dt(0)", length=2),
    ParameterSpec("substeps", "plant", 1, "RK4 steps per control period", minimum=1, maximum=1000),
    ParameterSpec("disturbance.noise_std", "plant", 0.0, "standard deviation of d (1.0 = randn)",
                  minimum=0.0),
    ParameterSpec("disturbance.sample_time", "plant", 0.0,
                  "time one random sample of d is held (a whole number of dt; 0 = dt)", minimum=0.0),
    ParameterSpec("disturbance.seed", "plant", 0, "seed of the disturbance generator", minimum=0),
    ParameterSpec("disturbance.step_amplitude", "plant", [0.0, 0.0], "[d_x, d_y] of the step", length=2),
    ParameterSpec("disturbance.step_time", "plant", 20.0, "start of the step (non-dimensional time)",
                  minimum=0.0),
    ParameterSpec("lockstep.subscribers", "plant", 2,
                  "subscribers of 'state' to wait for before step 0 (controller, estimator, recorder)",
                  minimum=1, maximum=64),
    ParameterSpec("lockstep.recorder_window", "plant", 0,
                  "if > 0, state k waits for the recorder to confirm step k - window; 0 = no recorder. "
                  "At least 16 (the recorder confirms every 16 steps) and at most 48 (the loop topics "
                  "keep 64 messages, so the recorder can lag 48 steps without a loss)",
                  minimum=0, maximum=48),
    # Controller.
    ParameterSpec("law", "controller", "abc", "control law", choices=("abc", "dull", "park")),
    _pd("gains.c2", "controller", "c2 of the second step (Park's K_v), row-major 2x2", read_only=False),
    ParameterSpec("robust.rho", "controller", 0.0, "robust gain rho of -rho sgn(e2); 0 = off",
                  minimum=0.0, read_only=False),
    ParameterSpec("robust.boundary_layer", "controller", 0.0,
                  "boundary layer phi: sat(e2/phi) instead of sgn(e2); 0 = plain sgn",
                  minimum=0.0, read_only=False),
    # Estimator.
    ParameterSpec("adaptation.gamma_d", "estimator", 100.0, "gamma_D", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_k", "estimator", 100.0, "gamma_K", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_omega", "estimator", 100.0, "gamma_Omega", minimum=0.0,
                  open_minimum=True, read_only=False),
    ParameterSpec("initial_estimate.scale", "estimator", 1.0,
                  "D^(0) = scale D0, K^(0) = scale K0 (D0, K0 nominal)", minimum=0.0),
    ParameterSpec("initial_estimate.omega_z", "estimator", 0.0, "Omega^_z(0) (units of omega0)"),
    # Recorder.
    ParameterSpec("recorder.path", "recorder", "", "bag directory to write (must not exist); '' = none"),
    ParameterSpec("recorder.storage", "recorder", "mcap", "bag storage plugin", choices=("mcap", "sqlite3")),
    ParameterSpec("recorder.topics", "recorder", ["state", "estimates", "control", "/clock"],
                  "loop topics a step must have on all of them to count as recorded"),
)

SPECS: dict[str, ParameterSpec] = {s.name: s for s in SCHEMA}
NODE_GROUPS: dict[str, str] = {
    "plant_node": "plant",
    "controller_node": "controller",
    "estimator_node": "estimator",
    "recorder_node": "recorder",
}


def specs_for(group: str) -> list[ParameterSpec]:
    """Return the specs a node of ``group`` declares: the shared ones and its own."""
    return [s for s in SCHEMA if s.group in ("shared", group)]


def check_value(spec: ParameterSpec, value: Any) -> Value:
    """Validate ``value`` against ``spec`` and return it in canonical form.

    Raises:
        ParameterError: naming the parameter, the value and the allowed range.
    """
    def fail(why: str) -> ParameterError:
        return ParameterError(f"parameter '{spec.name}' = {value!r} {why}; allowed: {spec.allowed}")

    default = spec.default
    if isinstance(default, list) and default and isinstance(default[0], str):
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise fail("is not an array of strings")
        return list(value)
    if isinstance(default, list):
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, float) and not isinstance(v, bool) for v in value
        ):
            raise fail("is not an array of doubles (write 1.0, not 1)")
        if spec.length is not None and len(value) != spec.length:
            raise fail(f"has length {len(value)}")
        values = [float(v) for v in value]
        if not all(math.isfinite(v) for v in values):
            raise fail("is not finite")
        _check_range(spec, values, fail)
        if spec.matrix == "symmetric_pd":
            m = np.array(values).reshape(2, 2)
            if m[0, 1] != m[1, 0]:
                raise fail("is not symmetric")
            if np.linalg.eigvalsh(m).min() <= 0.0:
                raise fail("is not positive definite")
        return values
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise fail("is not a bool")
        return value
    if isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise fail("is not an integer")
        _check_range(spec, [value], fail)
        return value
    if isinstance(default, float):
        if not isinstance(value, float):
            raise fail("is not a double (write 1.0, not 1)")
        if not math.isfinite(value):
            raise fail("is not finite")
        _check_range(spec, [value], fail)
        return value
    if not isinstance(value, str):
        raise fail("is not a string")
    if spec.choices and value not in spec.choices:
        raise fail("is not allowed")
    return value


def _check_range(spec: ParameterSpec, values: list, fail) -> None:
    for v in values:
        if spec.minimum is not None and (v < spec.minimum or (spec.open_minimum and v == spec.minimum)):
            raise fail("is out of range")
        if spec.maximum is not None and v > spec.maximum:
            raise fail("is out of range")


def _flatten(block: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in block.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter YAML file into {node name: {parameter: value}}.

    Node names are given without leading slash; ``/**`` stays ``/**``.
    """
    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    nodes: dict[str, dict[str, Any]] = {}
    for key, block in doc.items():
        if not isinstance(block, Mapping) or "ros__parameters" not in block:
            raise ParameterError(f"{path}: '{key}' has no 'ros__parameters' block")
        name = key if key == "/**" else str(key).lstrip("/")
        nodes[name] = _flatten(block["ros__parameters"])
    return nodes


def load_parameters(*paths: str | Path) -> dict[str, Value]:
    """Merge parameter files as the nodes of the loop see them, and validate.

    Later files override earlier ones; ``/**`` applies to every node and a node's
    own block to its group. Unknown names are rejected.

    Returns:
        {name: value} for every name in ``SCHEMA``, defaults filled in.
    """
    values: dict[str, Value] = {s.name: s.default for s in SCHEMA}
    for path in paths:
        for node, block in read_parameter_file(path).items():
            if node != "/**" and node not in NODE_GROUPS:
                continue  # other nodes' blocks, e.g. the recorder's
            group = None if node == "/**" else NODE_GROUPS[node]
            for name, value in block.items():
                spec = SPECS.get(name)
                if spec is None or (group is not None and spec.group not in ("shared", group)):
                    if name == "use_sim_time":
                        continue
                    if spec is None:
                        raise ParameterError(f"{path}: unknown parameter '{name}' for {node}")
                    continue
                values[name] = check_value(spec, value)
    return values
