"""Parameter declarations and the one validator every node, file reader and tool uses.

A ``ParameterSpec`` declares one ROS parameter (type by its default, range, unit,
whether it may change mid-run). Specs are declared beside the code they
configure (this module: the shared, plant, recorder and player ones;
``gyro_controller.parameters`` and ``gyro_estimator.parameters`` theirs) and
gathered into one ``Schema`` (``gyro_sim.loop.schema.SCHEMA``). ``Schema.resolve``
is the only place a value is checked, so a file the graph rejects is rejected
by the pure loop and by the offline tools, with the same message.
"""

from __future__ import annotations

import array
import difflib
import math
import os
import stat
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gyro_sim.core.model import VARIATION_ENTRIES
from gyro_sim.core.yaml_text import AliasRefused, brief, load_yaml

Value = bool | int | float | str | list[float] | list[str]
"""A validated parameter value, in the Python type of its spec's default."""

NODE_GROUPS: dict[str, str] = {
    "plant_node": "plant",
    "controller_node": "controller",
    "estimator_node": "estimator",
    "recorder_node": "recorder",
    "player_node": "player",
    "gyro_node": "gyro",
}
"""Parameter group of each node (``shared`` is every loop node's, from ``/**``)."""

LOOP_GROUPS = ("plant", "controller", "estimator", "recorder")
"""Groups whose nodes take part in the lockstep and declare the ``shared`` parameters."""
GYRO_GROUPS = ("shared", "plant", "controller", "estimator", "gyro")
"""What ``gyro_node`` declares: the whole loop's parameters and its own (``gyro``)."""


class ParameterError(ValueError):
    """A parameter value that is malformed, out of its allowed range, or unknown."""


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
        smallest_on: For a quantity where 0 is off: the smallest value that is on (below it the
            physics underflows a double: a 1e-300 K temperature made a singular Fisher matrix).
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
    smallest_on: float | None = None

    @property
    def allowed(self) -> str:
        """Human-readable statement of the allowed values."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        if self.length is not None:
            parts.append(f"{self.length} finite doubles")
        lo = "" if self.minimum is None else f"{'>' if self.open_minimum else '>='} {self.minimum:g}"
        if self.smallest_on is not None:
            lo = f"0 (off) or >= {self.smallest_on:g}"
        hi = "" if self.maximum is None else f"<= {self.maximum:g}"
        if lo or hi:
            parts.append(" and ".join(p for p in (lo, hi) if p))
        if self.matrix == "symmetric_pd":
            parts.append("a symmetric positive definite 2x2 matrix, row-major")
        if not parts:
            parts.append("list of strings" if isinstance(self.default, list) else type(self.default).__name__)
        return ", ".join(parts)


def symmetric_pd(name: str, group: str, description: str, diag: float = 20.0,
                 read_only: bool = True) -> ParameterSpec:
    """A 2×2 symmetric positive definite gain, row-major, defaulting to ``diag`` · I."""
    return ParameterSpec(name, group, [diag, 0.0, 0.0, diag], description, length=4,
                         matrix="symmetric_pd", read_only=read_only)


def check_value(spec: ParameterSpec, value: object) -> Value:
    """Validate ``value`` against ``spec`` and return it in canonical form.

    Arrays may come as lists, tuples, numpy arrays or ``array.array`` (what rclpy
    delivers from the parameter service).

    Raises:
        ParameterError: naming the parameter, the value and the allowed range.
    """
    def fail(why: str) -> ParameterError:
        shown = list(value) if isinstance(value, (array.array, np.ndarray)) else value
        return ParameterError(f"parameter '{spec.name}' = {brief(shown)} {why}; allowed: {spec.allowed}")

    default = spec.default
    if isinstance(default, list):
        items = list(value) if isinstance(value, (list, tuple, array.array, np.ndarray)) else None
        if default and isinstance(default[0], str):
            if items is None or not all(isinstance(v, str) for v in items):
                raise fail("is not an array of strings")
            return [str(v) for v in items]
        if items is None or not all(isinstance(v, (float, np.floating)) for v in items):
            raise fail("is not an array of doubles (write 1.0, not 1)")
        if spec.length is not None and len(items) != spec.length:
            raise fail(f"has length {len(items)}")
        floats = [float(v) for v in items]
        if not all(math.isfinite(v) for v in floats):
            raise fail("is not finite")
        _check_range(spec, floats, fail)
        if spec.matrix == "symmetric_pd":
            m = np.array(floats).reshape(2, 2)
            if m[0, 1] != m[1, 0]:
                raise fail("is not symmetric")
            if np.linalg.eigvalsh(m).min() <= 0.0:
                raise fail("is not positive definite")
        return floats
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise fail("is not a bool")
        return value
    if isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise fail("is not an integer")
        if not -(2**63) <= value < 2**63:
            raise fail("is not a 64-bit integer (a ROS integer parameter)")
        _check_range(spec, [float(value)], fail)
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


def _check_range(spec: ParameterSpec, values: list[float], fail: Callable[[str], ParameterError]) -> None:
    for v in values:
        if spec.smallest_on is not None and v != 0.0 and abs(v) < spec.smallest_on:
            raise fail("is out of range")
        if spec.minimum is not None and (v < spec.minimum or (spec.open_minimum and v == spec.minimum)):
            raise fail("is out of range")
        if spec.maximum is not None and v > spec.maximum:
            raise fail("is out of range")


class Schema:
    """An ordered, name-unique set of parameter specs: the one validator.

    Args:
        groups: Sequences of specs, concatenated in order.
    """

    def __init__(self, *groups: Iterable[ParameterSpec]) -> None:
        self._specs = [s for g in groups for s in g]
        self.specs: dict[str, ParameterSpec] = {s.name: s for s in self._specs}
        if len(self.specs) != len(self._specs):
            raise ValueError("a parameter is declared twice")

    def __iter__(self) -> Iterator[ParameterSpec]:
        """The specs in declaration order."""
        return iter(self._specs)

    def add(self, specs: Iterable[ParameterSpec]) -> None:
        """Declare more specs (a law's own), or ValueError if a name is taken."""
        new = list(specs)
        names = [s.name for s in new]
        twice = sorted({n for n in names if n in self.specs or names.count(n) > 1})
        if twice:
            raise ValueError(f"parameters declared twice: {twice}")
        self._specs += new
        self.specs.update((s.name, s) for s in new)

    def replace(self, spec: ParameterSpec) -> None:
        """Put ``spec`` in the place of the spec of its name (e.g. ``law`` with another law's choice)."""
        self._specs[self._specs.index(self.specs[spec.name])] = spec
        self.specs[spec.name] = spec

    def remove(self, names: Iterable[str]) -> None:
        """Drop the specs of ``names``."""
        gone = set(names)
        self._specs = [s for s in self._specs if s.name not in gone]
        self.specs = {s.name: s for s in self._specs}

    def closest(self, name: str) -> str:
        """`` (closest known: 'gains.c2')`` for a misspelt name, or ``""`` if nothing is close."""
        match = difflib.get_close_matches(name, list(self.specs), n=1)
        return f" (closest known: '{match[0]}')" if match else ""

    def for_group(self, group: str) -> list[ParameterSpec]:
        """The specs a node of ``group`` declares: its own, and the shared ones for a loop node."""
        if group == "gyro":
            return [s for s in self._specs if s.group in GYRO_GROUPS]
        shared = ("shared",) if group in LOOP_GROUPS else ()
        return [s for s in self._specs if s.group == group or s.group in shared]

    def defaults(self) -> dict[str, Value]:
        """{name: default} of every spec."""
        return {s.name: s.default for s in self._specs}

    def resolve(self, updates: Iterable[tuple[str, object]], base: Mapping[str, Value] | None = None,
                where: str = "") -> dict[str, Value]:
        """Return ``base`` (default: the defaults) with ``updates`` validated and applied in order.

        Args:
            updates: (name, value) pairs.
            base: Already validated values to start from.
            where: Prefix for error messages (e.g. the file's path).

        Raises:
            ParameterError: on an unknown name or a bad value.
        """
        values = dict(self.defaults() if base is None else base)
        for name, value in updates:
            spec = self.specs.get(name)
            if spec is None:
                raise ParameterError(f"{where}unknown parameter '{name}'{self.closest(name)}")
            values[name] = check_value(spec, value)
        return values

    def load_files(self, *paths: str | Path) -> dict[str, Value]:
        """Merge ROS 2 parameter files as the loop's nodes see them, and validate.

        Later files override earlier ones; ``/**`` applies to every node and a node's
        own block to its group. Unknown names are rejected; a name of another group in
        a node's block, and ``use_sim_time`` (rclpy's), are passed over, as the node does.

        Returns:
            {name: value} for every spec, defaults filled in.
        """
        values = self.defaults()
        for path in paths:
            for node, block in read_parameter_file(path).items():
                group = NODE_GROUPS.get(node.rsplit("/", 1)[-1])
                if node != "/**" and group is None:
                    near = difflib.get_close_matches(node.rsplit("/", 1)[-1], list(NODE_GROUPS), n=1, cutoff=0.8)
                    if near:  # 'plantnode' is a typo, not another package's node: its values would be lost
                        raise ParameterError(f"{path}: unknown node block '{node}' (closest known: '{near[0]}')")
                    continue  # blocks of nodes that are not gyro_loop's
                own = None if group is None else {s.name for s in self.for_group(group)}
                # Another group's parameter in a node's block is not that node's: it ignores it.
                pairs = [(n, v) for n, v in block.items()
                         if n != "use_sim_time" and (own is None or n in own or n not in self.specs)]
                values = self.resolve(pairs, values, where=f"{path}: {node}: ")
        return values


def _flatten(block: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in block.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


MAX_YAML_BYTES = 1 << 20
"""The largest parameter file or spec read (1 MiB; the shipped ones are ~2 KB): a 5 MB file took the
pure-Python parser 220 s and 750 MB before its error."""


def read_regular_text(path: str | Path, label: str, what: str, limit: int) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes.

    Opened with O_NONBLOCK: a FIFO or a terminal given as the file is refused, never waited on.

    Raises:
        ParameterError: one line: ``{label}: {what} is not a regular file``, ``… is N MB; allowed: …``,
            or ``{label}: cannot read {what}: …`` (missing, unreadable, not UTF-8).
    """
    try:
        with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), encoding="utf-8") as f:
            status = os.fstat(f.fileno())
            if not stat.S_ISREG(status.st_mode):
                raise ParameterError(f"{label}: {what} is not a regular file")
            if status.st_size > limit:
                raise ParameterError(f"{label}: {what} is {status.st_size / 1e6:.1f} MB; allowed: at most "
                                     f"{limit >> 20} MiB")
            return f.read()
    except OSError as exc:
        raise ParameterError(f"{label}: cannot read {what}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"{label}: cannot read {what}: not UTF-8 text") from None


def read_yaml_mapping(path: str | Path, what: str, shape: str) -> Mapping[str, Any]:
    """A YAML file that must hold a mapping (empty file: an empty one), at most ``MAX_YAML_BYTES``.

    Raises:
        ParameterError: one line: ``{path}: cannot read {what}: …``, too large, not YAML, or
            ``{shape}, not a list``.
    """
    text = read_regular_text(path, str(path), what, MAX_YAML_BYTES)
    try:
        doc = load_yaml(text) or {}
    except AliasRefused as exc:
        raise ParameterError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not a YAML file: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: {shape}, not a {type(doc).__name__}")
    return doc


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter YAML file into {node name: {parameter: value}}.

    Node names are given without leading slash; ``/**`` stays ``/**``.

    Raises:
        ParameterError: if the file is missing, not YAML, or not a mapping of
            ``ros__parameters`` blocks.
    """
    doc = read_yaml_mapping(path, "the parameter file", "a parameter file is a mapping of node names")
    nodes: dict[str, dict[str, Any]] = {}
    for key, block in doc.items():
        if not isinstance(block, Mapping) or not isinstance(block.get("ros__parameters"), Mapping):
            raise ParameterError(f"{path}: '{key}' has no 'ros__parameters' block")
        name = key if key == "/**" else str(key).lstrip("/")
        nodes[name] = _flatten(block["ros__parameters"])
    return nodes


def as_float(value: Value) -> float:
    """A validated double parameter as ``float``."""
    if isinstance(value, float):
        return value
    raise TypeError(f"not a double: {value!r}")


def as_int(value: Value) -> int:
    """A validated integer parameter as ``int``."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    raise TypeError(f"not an integer: {value!r}")


def as_str(value: Value) -> str:
    """A validated string parameter as ``str``."""
    if isinstance(value, str):
        return value
    raise TypeError(f"not a string: {value!r}")


def as_floats(value: Value) -> list[float]:
    """A validated double-array parameter as ``list[float]``."""
    if isinstance(value, list) and all(isinstance(v, float) for v in value):
        return [float(v) for v in value]
    raise TypeError(f"not an array of doubles: {value!r}")


def as_strs(value: Value) -> list[str]:
    """A validated string-array parameter as ``list[str]``."""
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return [str(v) for v in value]
    raise TypeError(f"not an array of strings: {value!r}")


def as_bool(value: Value) -> bool:
    """A validated bool parameter as ``bool``."""
    if isinstance(value, bool):
        return value
    raise TypeError(f"not a bool: {value!r}")


LOOP_TOPIC_NAMES = ["state", "estimates", "control", "/clock"]
"""The loop's topics of one step (``gyro_sim.ros.topics`` names them STATE, ESTIMATES, CONTROL, CLOCK); the
default of the topic lists below."""
LOOP_DEPTH = 64
"""Messages a loop topic keeps (``gyro_sim.ros.qos.LOOP_QOS``; a bag states it as the offered QoS)."""
RECORDER_WINDOW = 48
"""The largest (and the found) ``lockstep.recorder_window``: the loop topics keep ``LOOP_DEPTH`` messages, so a
recorder that confirms every 16 steps can lag 48 without a loss."""

CORE_PARAMETERS: tuple[ParameterSpec, ...] = (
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
    symmetric_pd("gains.c1", "shared", "c1 of the virtual control alpha1 (Park's lambda), row-major 2x2"),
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
    ParameterSpec("lockstep.run_id", "shared", "",
                  "the run's id, sent as header.frame_id of state, control, estimates and recorder/progress: "
                  "a node takes part only in the messages of its run. Empty: the plant draws one (16 hex "
                  "digits), the other nodes take the plant's from its run_parameters. Letters, digits, '_', "
                  "'-'; at most 32"),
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
    *(ParameterSpec(f"variation.{name}", "plant", 0.0,
                    f"further relative change of {name} alone, added to its group's (Monte Carlo draws)",
                    minimum=-0.9 if name[-2] == name[-1] else -10.0, maximum=10.0)
      for name in VARIATION_ENTRIES),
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
    ParameterSpec("noise.temperature", "plant", 0.0,
                  "temperature T [K] of the thermomechanical force noise (PSD 2 k_B T d of the true plant's "
                  "damping, discretised exactly over the period); 0 = off. Seeded by disturbance.seed",
                  minimum=0.0, maximum=1e12, smallest_on=1e-6),
    ParameterSpec("readout.position_noise", "shared", 0.0,
                  "the pick-off's white noise [m/sqrt(Hz)], one-sided, per axis (x, y independent): the loop then "
                  "sees the measured position only, and estimator.method must be 'kalman' (its q^, dq^ feed the "
                  "law); 0 = off: the loop reads the exact state. Seeded by disturbance.seed. Every node reads it (the "
                  "controller then reads the filter's 'observed_state', the plant publishes 'measured_position'). "
                  "From 1e-18 (a thousandth of "
                  "the Brownian motion's equivalent: below it the Kalman filter's noise covariance underflows)",
                  minimum=0.0, maximum=1e-3, smallest_on=1e-18),
    ParameterSpec("readout.bits", "shared", 0,
                  "the position ADC's resolution over +-readout.full_scale (a clipped sample is counted: "
                  "'position_clipped' in the metrics and the plant's /diagnostics); 0 = no ADC", minimum=0, maximum=32),
    ParameterSpec("readout.full_scale", "shared", 2e-6,
                  "the position ADC's full scale [m] (+- this; from 1 pm, so that an LSB stays a number)",
                  minimum=1e-12, maximum=1.0),
    ParameterSpec("readout.delay", "shared", 0.0,
                  "the front end's group delay [s] on x (a sample at t_k reads q(t_k - delay)); the Kalman filter "
                  "knows it (calibrated) and compensates it. At most one control period with "
                  "readout.delay_mismatch", minimum=0.0, maximum=1e-3),
    ParameterSpec("readout.delay_error", "shared", 0.0,
                  "the error [s] of the filter's calibration of readout.delay: it undoes readout.delay + this on "
                  "both axes, so both are read this much early or late against the drive (law ftr's quadrature "
                  "then leaks into the rate: ../shared/physics/READOUT.md; 1 ns: -8,800 deg/h for law ftr); 0 = "
                  "calibrated. readout.delay + this within +- one control period",
                  minimum=-1e-3, maximum=1e-3),
    ParameterSpec("readout.delay_mismatch", "shared", 0.0,
                  "y's group delay minus x's [s], which the Kalman filter does not know (uncalibrated): a bias of "
                  "the rate (1 ns: ~4,400 deg/h for least squares, ../shared/physics/READOUT.md)",
                  minimum=-1e-3, maximum=1e-3),
    ParameterSpec("readout.delay_flicker", "shared", 0.0,
                  "the front end's 1/f phase: y's delay mismatch wanders as flicker noise of this Allan deviation "
                  "[s] on its floor (0.3 s ... 1,000 s; gyro_sim/core/flicker.py), which the Kalman filter does not "
                  "know: the rate's bias instability (S x it, S the rate's sensitivity to readout.delay_mismatch); "
                  "0 = off. Seeded by disturbance.seed", minimum=0.0, maximum=1e-9, smallest_on=1e-18),
    ParameterSpec("actuator.bits", "shared", 0,
                  "the force DAC's resolution over +-actuator.full_scale (a clipped period is counted: "
                  "'force_clipped' in the metrics and the controller's /diagnostics); 0 = no DAC. The "
                  "controller writes its codes, the plant checks them", minimum=0, maximum=32),
    ParameterSpec("actuator.full_scale", "shared", 5e-3,
                  "the force DAC's full scale [N] (+- this; from 1 fN, so that an LSB stays a number)",
                  minimum=1e-15, maximum=1e3),
    ParameterSpec("actuator.noise", "shared", 0.0,
                  "the drive's fractional force noise [1/sqrt(Hz)], one-sided (dF/F = 2 dV/V of the drive voltage): "
                  "the force the loop commands reaches the mass as F (1 + n); 0 = off. Seeded by disturbance.seed",
                  minimum=0.0, maximum=1e-2),
    ParameterSpec("drift.temperature_std", "plant", 0.0,
                  "std [K] of the device temperature's Gauss-Markov wander, which moves k_xx, k_yy, k_xy and d_xy "
                  "by drift.coefficients; 0 = off. Sampled every 1000 periods, seeded by disturbance.seed",
                  minimum=0.0, maximum=1e3),
    ParameterSpec("drift.time_constant", "plant", 100.0,
                  "correlation time tau [s of physical time] of the temperature wander (from 1 us, a control "
                  "period's order)", minimum=1e-6, maximum=1e12),
    ParameterSpec("drift.thermal_time", "plant", 0.0,
                  "the die's thermal time constant tau_th [s]: its temperature follows the Gauss-Markov environment "
                  "through a first-order low-pass (smooth: no white jumps every 1000 periods; drift.temperature_std "
                  "stays the die's std); 0 = off, the die is the Gauss-Markov process itself (on: from 1 us)",
                  minimum=0.0, maximum=1e9, smallest_on=1e-6),
    ParameterSpec("drift.coefficients", "plant", [-6e-5, 1e-3, 1e-3],
                  "[c_k, c_q, c_d]: relative change per kelvin [1/K] of k_xx and k_yy (2 x the frequency's TCF; "
                  "silicon -30 ppm/K), of k_xy (quadrature) and of d_xy (damping coupling)", length=3),
    ParameterSpec("lockstep.subscribers", "plant", 2,
                  "subscribers of 'state' to wait for before step 0 (controller, estimator; a recorder found "
                  "with lockstep.recorder_window = -1 adds itself); behind a pick-off one less, of "
                  "'measured_position' (the controller reads the filter's 'observed_state')",
                  minimum=1, maximum=64),
    ParameterSpec("lockstep.recorder_window", "plant", -1,
                  "if > 0, state k waits for the recorder to confirm step k - window; 0 = no recorder; -1 = "
                  f"find out: {RECORDER_WINDOW} if a recorder (a publisher of 'recorder/progress') is there when "
                  "the other peers are, or within lockstep.recorder_grace after, else 0. At least 16 (the recorder "
                  f"confirms every 16 steps) and at most {RECORDER_WINDOW} (the loop topics keep 64 messages, so "
                  f"the recorder can lag {RECORDER_WINDOW} steps without a loss)",
                  minimum=-1, maximum=RECORDER_WINDOW),
    ParameterSpec("lockstep.recorder_grace", "plant", 2.0,
                  "with lockstep.recorder_window = -1: wall time [s] the plant waits for a recorder once its "
                  "other peers are there, before it starts without one", minimum=0.0),
    # The true rate Omega_z(t) = physical.omega_z + the profile.
    ParameterSpec("rate.profile", "plant", "constant", "time course of the true rate added to physical.omega_z",
                  choices=("constant", "step", "ramp", "sine", "chirp", "topic")),
    ParameterSpec("rate.input_required", "plant", True,
                  "profile 'topic': before period k the plant waits for a sample on 'angular_rate_input' stamped "
                  ">= t_k (deterministic); False: it uses what has arrived (physical.omega_z before the first)"),
    ParameterSpec("rate.amplitude", "plant", 0.0, "step height, or sine/chirp amplitude [rad/s]"),
    ParameterSpec("rate.start", "plant", 0.0, "time of the step, start of the ramp (non-dimensional time)",
                  minimum=0.0),
    ParameterSpec("rate.slope", "plant", 0.0, "ramp slope [rad/s^2 of physical time]"),
    ParameterSpec("rate.frequency", "plant", 0.0, "sine frequency [Hz of physical time]", minimum=0.0),
    ParameterSpec("rate.phase", "plant", 0.0, "sine phase [rad]"),
    ParameterSpec("rate.sweep", "plant", [0.0, 0.0], "chirp: [start, end] frequency, linear over the horizon "
                  "[Hz of physical time]", length=2, minimum=0.0),
    # Recorder.
    ParameterSpec("recorder.path", "recorder", "", "bag directory to write (must not exist); '' = none"),
    ParameterSpec("recorder.storage", "recorder", "mcap", "bag storage plugin", choices=("mcap", "sqlite3")),
    ParameterSpec("recorder.topics", "recorder", LOOP_TOPIC_NAMES,
                  "loop topics a step must have on all of them to count as recorded; behind a pick-off "
                  "(readout.*) also 'measured_position' and 'observed_state', what the loop saw"),
    # Player (not a lockstep node: no shared parameters).
    ParameterSpec("player.bag", "player", "", "bag directory to play"),
    ParameterSpec("player.mode", "player", "lockstep", "how to pace the messages",
                  choices=("fast", "realtime", "lockstep")),
    ParameterSpec("player.rate", "player", 1.0,
                  "realtime mode: sim seconds per wall second (1e-3: a 40 ms run in 40 s)", minimum=0.0,
                  open_minimum=True),
    ParameterSpec("player.topics", "player", LOOP_TOPIC_NAMES, "recorded topics to play"),
    ParameterSpec("player.start_time", "player", 0.0, "first sim time to play [s of physical time]", minimum=0.0),
    ParameterSpec("player.stop_time", "player", -1.0, "last sim time to play [s of physical time]; < 0: to the end"),
    ParameterSpec("player.lockstep_topic", "player", "estimates", "lockstep mode: the consumer's reply topic"),
    ParameterSpec("player.lockstep_timeout", "player", 10.0, "lockstep mode: wall time [s] to wait for a reply",
                  minimum=0.0, open_minimum=True),
    ParameterSpec("player.reply_ahead", "player", True,
                  "lockstep mode: the reply to step k is stamped after t_k (the estimator answers x_k with "
                  "theta_(k+1)); False: stamped t_k (a controller's u_k)"),
    ParameterSpec("player.subscribers", "player", 1,
                  "subscribers each played topic must have before the first message", minimum=0, maximum=64),
    ParameterSpec("player.replaced_nodes", "player", ["/estimator_node", "/recorder_node"],
                  "nodes whose recorded run_parameters are not replayed (they run anew)"),
)
"""The parameters of the plant, the recorder, the player and those every loop node shares."""

GYRO_AXES = ("x", "y", "z")
TRUTH_TYPES = ("imu", "odometry", "vector3")
"""``gyro.truth_type``: sensor_msgs/Imu (angular_velocity), nav_msgs/Odometry (twist.twist.angular),
geometry_msgs/Vector3Stamped (vector)."""

GYRO_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("gyro.axes", "gyro", ["z"],
                  "the axes the gyro senses: ['z'] (one device) or a subset of ['x', 'y', 'z'] (a triad: independent "
                  "devices, each its own seed, tolerance draw and noise); 'imu' carries each axis's rate and variance"),
    ParameterSpec("gyro.tolerance", "gyro", 0.0,
                  "relative tolerance of each axis's device: k_xx, k_yy, k_xy, d_xx, d_yy, d_xy of its true plant "
                  "drawn uniformly within +- this (on top of variation.*), seeded by the axis's seed; 0 = every axis "
                  "the same device", minimum=0.0, maximum=0.5),
    ParameterSpec("gyro.truth_topic", "gyro", "",
                  "topic of the robot's true angular velocity (a simulator's ground truth), applied by stamp from the "
                  "first control period at or after it (zero-order hold; a late sample from the next period); each "
                  "axis takes its component. '' = the rate profile (physical.omega_z + rate.*) on every axis"),
    ParameterSpec("gyro.truth_type", "gyro", "imu", "message type of gyro.truth_topic: 'imu' sensor_msgs/Imu "
                  "(angular_velocity), 'odometry' nav_msgs/Odometry (twist.twist.angular), 'vector3' "
                  "geometry_msgs/Vector3Stamped (vector) [rad/s]", choices=TRUTH_TYPES),
    ParameterSpec("gyro.duration", "gyro", 0.0,
                  "seconds of the node's clock the gyro runs, then exits 0; 0 = until stopped", minimum=0.0,
                  maximum=1e9),
    ParameterSpec("gyro.bag", "gyro", "",
                  "bag directory (must not exist) the gyro writes its 'imu' messages to, with the loop's parameters "
                  "(gyro_analyze reads it: Allan deviation per axis, ARW limit); '' = none"),
)
"""``gyro_node``'s own parameters (it declares the loop's too: ``GYRO_GROUPS``)."""
