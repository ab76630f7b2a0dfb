"""The Monte Carlo spec: which parameters are drawn from which distribution, over which grid.

A spec is a YAML mapping::

    base: [abc.yaml]                # parameter files (relative to the spec), as the nodes read them
    seed: 2026                      # master seed
    members: 500                    # draws per grid point
    fixed: {horizon: 40.0}          # every member
    grid:                           # cartesian product; each point gets ``members`` draws
      law: [abc, park]
      estimator:                    # an axis of bundles: several parameters per value, with a label
        - {label: gradient, estimator.method: gradient}
        - {label: least squares, estimator.method: least_squares, correction.gamma: [100.0, 100.0, 100.0]}
    draw:                           # one distribution per parameter
      variation.k_xx: {uniform: [-0.2, 0.2]}
      disturbance.seed: {integers: [0, 1000000]}
    criteria:                       # success: every bound holds (metric names of gyro_sim.loop.batch.METRICS)
      rms_e1_last_quarter_x: {max: 0.02}

Member i's draws come from ``SeedSequence([seed, i])``, in the sorted order of the drawn
names: a member's parameters do not depend on how the members are chunked or on the
workers. Every name and value goes through the one validator (``SCHEMA``), so a bad name
or a value outside a parameter's range is a ``ParameterError`` naming it.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from gyro_sim.core.parameters import ParameterError, Value, read_yaml_mapping
from gyro_sim.core.yaml_text import brief
from gyro_sim.loop.batch import METRICS
from gyro_sim.loop.schema import SCHEMA

DISTRIBUTIONS = ("uniform", "normal", "log_uniform", "integers", "choice")
"""``uniform: [lo, hi]``, ``normal: [mean, std]``, ``log_uniform: [lo, hi]`` (lo > 0),
``integers: [lo, hi]`` (lo ≤ n < hi), ``choice: [a, b, …]``."""
BOUNDS = ("max", "min", "abs_max")
DEFAULT_CRITERIA: dict[str, dict[str, float]] = {
    "diverged": {"max": 0.0},
    "rms_e1_last_quarter_x": {"max": 0.02},
    "rms_e1_last_quarter_y": {"max": 0.02},
    "omega_error_rel": {"abs_max": 0.05},
}
"""Success unless the spec says otherwise: no divergence, RMS e1 in the last quarter inside the
2 % settling band, |Ω̂ − Ω_z| ≤ 5 % of Ω_z at the end (adaptive laws only: NaN passes for dull)."""
MAX_MEMBERS = 1_000_000
MAX_STUDY = 10_000_000
"""Members of a whole study (grid points × members) at most: a grid is a product, and nine axes of ten
values are 10⁹ points (such a spec was accepted and hung enumerating them)."""


@dataclass(frozen=True)
class Distribution:
    """One drawn parameter.

    Attributes:
        name: Parameter name (a key of ``SCHEMA``).
        kind: One of ``DISTRIBUTIONS``.
        args: Its arguments as written.
    """

    name: str
    kind: str
    args: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Value:
        """One value, in the parameter's type (float, int, or the chosen item)."""
        a = self.args
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "log_uniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "integers":
            return int(rng.integers(a[0], a[1]))
        item: Value = a[int(rng.integers(len(a)))]
        return item

    def support(self) -> list[Any]:
        """Values that bound what ``draw`` gives (checked against the parameter's range up front)."""
        if self.kind == "choice":
            return list(self.args)
        if self.kind == "integers":
            return [int(self.args[0]), int(self.args[1]) - 1]
        if self.kind == "normal":
            return [float(self.args[0])]
        return [float(self.args[0]), float(self.args[1])]


@dataclass(frozen=True)
class GridAxis:
    """One axis of the grid.

    Attributes:
        name: A parameter name, or the name of an axis of bundles.
        values: Per position on the axis, the parameters it sets (one for a parameter axis).
        labels: Per position, its label in the report.
    """

    name: str
    values: tuple[dict[str, Value], ...]
    labels: tuple[str, ...]

    @property
    def parameters(self) -> list[str]:
        """Every parameter the axis sets somewhere, in order of appearance."""
        return list(dict.fromkeys(n for v in self.values for n in v))


@dataclass(frozen=True)
class Member:
    """One member of the study.

    Attributes:
        index: Global member index (0 …).
        point: Index of its grid point.
        overrides: Its parameters beyond the base files: fixed, grid and drawn values.
    """

    index: int
    point: int
    overrides: dict[str, Value]


@dataclass(frozen=True)
class MonteCarloSpec:
    """A validated spec (see the module docstring).

    Attributes:
        base: Parameter files every member starts from.
        base_values: Their validated values.
        seed: Master seed.
        members: Draws per grid point.
        fixed: Values for every member.
        grid: The grid's axes; members are drawn at every point of their cartesian product.
        draw: The drawn parameters, sorted by name.
        criteria: Metric → {bound: value}: a member succeeds when every bound holds.
        path: The spec file, if read from one.
    """

    base: tuple[Path, ...]
    base_values: dict[str, Value]
    seed: int
    members: int
    fixed: dict[str, Value]
    grid: tuple[GridAxis, ...]
    draw: tuple[Distribution, ...]
    criteria: dict[str, dict[str, float]] = field(default_factory=lambda: dict(DEFAULT_CRITERIA))
    path: Path | None = None

    def __post_init__(self) -> None:
        """Refuse a study larger than ``MAX_STUDY`` members before anything enumerates it."""
        if self.point_count * self.members > MAX_STUDY:
            raise ParameterError(f"the study has {self.point_count:,} grid points × {self.members:,} members = "
                                 f"{self.point_count * self.members:,} members; allowed: at most {MAX_STUDY:,}")

    @property
    def point_count(self) -> int:
        """Number of grid points (the product of the axes' lengths), without enumerating them."""
        return math.prod(len(a.values) for a in self.grid)

    @property
    def points(self) -> list[dict[str, Value]]:
        """The grid's points, in order (one empty point without a grid): the parameters each sets.

        A parameter that some bundle of an axis sets and another does not takes, where it is
        not set, its fixed or base value: every member has the same columns.
        """
        points = []
        for combo in product(*(a.values for a in self.grid)):
            point: dict[str, Value] = {}
            for axis, values in zip(self.grid, combo, strict=True):
                for name in axis.parameters:
                    point[name] = values.get(name, self.fixed.get(name, self.base_values[name]))
            points.append(point)
        return points

    @property
    def size(self) -> int:
        """Number of members: points × members."""
        return self.point_count * self.members

    def member(self, index: int) -> Member:
        """Member ``index``: its grid point's values, then its draws (in name order)."""
        point = index // self.members
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, index]))
        overrides = dict(self.fixed) | self.points[point]
        for d in self.draw:
            overrides[d.name] = d.draw(rng)
        return Member(index, point, overrides)

    def members_all(self) -> list[Member]:
        """Every member, in index order, each validated (a draw outside a parameter's range raises)."""
        out = []
        for i in range(self.size):
            m = self.member(i)
            try:
                SCHEMA.resolve(m.overrides.items(), self.base_values)
            except ParameterError as exc:
                raise ParameterError(f"member {i}: {exc}") from None
            out.append(m)
        return out

    def point_label(self, point: int) -> str:
        """``law=abc, estimator=least squares`` (or ``all`` without a grid)."""
        labels, rest = [], point
        for axis in reversed(self.grid):
            rest, i = divmod(rest, len(axis.values))
            labels.append(f"{axis.name}={axis.labels[i]}")
        return ", ".join(reversed(labels)) or "all"


def _short(value: Value) -> str:
    return "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value) + "]" \
        if isinstance(value, list) else str(value)


def _name(name: object, where: str) -> str:
    if not isinstance(name, str) or name not in SCHEMA.specs:
        raise ParameterError(f"{where}: unknown parameter '{name}'{SCHEMA.closest(str(name))}")
    return name


def _check(name: str, value: object, base: Mapping[str, Value], where: str) -> Value:
    try:
        return SCHEMA.resolve([(name, value)], base)[name]
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


def _distribution(name: str, body: object, base: Mapping[str, Value]) -> Distribution:
    where = f"draw: {name}"
    if not isinstance(body, Mapping) or len(body) != 1:
        raise ParameterError(f"{where}: write one distribution, e.g. {{uniform: [-0.2, 0.2]}}; "
                             f"allowed: {', '.join(DISTRIBUTIONS)}")
    ((kind, args),) = body.items()
    if kind not in DISTRIBUTIONS:
        raise ParameterError(f"{where}: unknown distribution '{kind}'; allowed: {', '.join(DISTRIBUTIONS)}")
    if not isinstance(args, Sequence) or isinstance(args, str) or not args:
        raise ParameterError(f"{where}: {kind} takes a list of arguments")
    if kind != "choice":
        if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
            raise ParameterError(f"{where}: {kind} takes two numbers, got {list(args)}")
        lo, hi = float(args[0]), float(args[1])
        if kind == "normal" and not hi > 0.0:
            raise ParameterError(f"{where}: normal takes [mean, std] with std > 0, got {list(args)}")
        if kind != "normal" and not lo < hi:
            raise ParameterError(f"{where}: {kind} takes [low, high] with low < high, got {list(args)}")
        if kind == "log_uniform" and lo <= 0.0:
            raise ParameterError(f"{where}: log_uniform takes 0 < low < high, got {list(args)}")
        if kind == "integers" and not all(isinstance(a, int) and -(2**63) <= a < 2**63 for a in args):
            raise ParameterError(f"{where}: integers takes two 64-bit integers, got {brief(list(args))}")
    d = Distribution(name, str(kind), tuple(args))
    for value in d.support():
        _check(name, value, base, where)
    return d


def load_spec(path: str | Path) -> MonteCarloSpec:
    """Read and validate a spec file.

    Raises:
        ParameterError: naming what is wrong (file, key, parameter, distribution, value).
    """
    path = Path(path)
    doc = read_yaml_mapping(path, "the spec", "a spec is a mapping (base, seed, members, fixed, grid, draw, criteria)")
    return parse_spec(doc, path.parent, path)


def parse_spec(doc: Mapping[str, Any], root: Path, path: Path | None = None) -> MonteCarloSpec:
    """Validate a spec given as a mapping; ``base`` files are relative to ``root``."""
    known = {"base", "seed", "members", "fixed", "grid", "draw", "criteria"}
    for key in doc:
        if key not in known:
            match = difflib.get_close_matches(str(key), sorted(known), n=1)
            hint = f" (closest known: '{match[0]}')" if match else ""
            raise ParameterError(f"unknown spec key '{key}'{hint}; allowed: {', '.join(sorted(known))}")
    base_names = doc.get("base") or []
    if isinstance(base_names, str):
        base_names = [base_names]
    base = tuple(p if p.is_absolute() else root / p for p in (Path(str(b)) for b in base_names))
    base_values = SCHEMA.load_files(*base)
    seed, members = doc.get("seed", 0), doc.get("members", 100)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"seed = {seed!r}: allowed: an integer >= 0")
    if not isinstance(members, int) or isinstance(members, bool) or not 1 <= members <= MAX_MEMBERS:
        raise ParameterError(f"members = {members!r}: allowed: an integer in 1 … {MAX_MEMBERS}")
    fixed = {_name(n, "fixed"): v for n, v in _mapping(doc, "fixed").items()}
    fixed = {n: _check(n, v, base_values, "fixed") for n, v in fixed.items()}
    values = SCHEMA.resolve(fixed.items(), base_values)
    grid = tuple(_axis(str(n), vs, values) for n, vs in _mapping(doc, "grid").items())
    draws = tuple(_distribution(_name(n, "draw"), body, values) for n, body in sorted(_mapping(doc, "draw").items()))
    gridded = [n for a in grid for n in a.parameters]
    drawn = {d.name for d in draws}
    clash = {n for n in gridded if gridded.count(n) > 1} | (set(gridded) & drawn)
    clash |= set(fixed) & (set(gridded) | drawn)
    if clash:
        raise ParameterError(f"parameter '{sorted(clash)[0]}' is given twice (fixed, grid, draw: once each)")
    criteria = dict(DEFAULT_CRITERIA)
    if "criteria" in doc:
        criteria = {}
        for metric, bounds in _mapping(doc, "criteria").items():
            if metric not in METRICS:
                match = difflib.get_close_matches(str(metric), list(METRICS), n=1)
                hint = f" (closest known: '{match[0]}')" if match else ""
                raise ParameterError(f"criteria: unknown metric '{metric}'{hint}")
            if not isinstance(bounds, Mapping) or not bounds or any(b not in BOUNDS for b in bounds):
                raise ParameterError(f"criteria: {metric}: a mapping of {', '.join(BOUNDS)} to numbers")
            criteria[str(metric)] = {str(b): float(v) for b, v in bounds.items()}
    return MonteCarloSpec(base, base_values, seed, members, fixed, grid, draws, criteria, path)


def _axis(name: str, values: object, base: Mapping[str, Value]) -> GridAxis:
    """A parameter axis (``law: [abc, park]``) or an axis of bundles (a list of mappings with a label)."""
    where = f"grid: {name}"
    if not isinstance(values, list) or not values:
        raise ParameterError(f"{where}: a non-empty list of values")
    if name in SCHEMA.specs:
        checked = [_check(name, v, base, where) for v in values]
        return GridAxis(name, tuple({name: v} for v in checked), tuple(_short(v) for v in checked))
    if not all(isinstance(v, Mapping) for v in values):
        raise ParameterError(f"{where}: unknown parameter '{name}'{SCHEMA.closest(name)}; an axis of bundles is a list "
                             "of mappings {label: …, parameter: value, …}")
    bundles, labels = [], []
    for i, v in enumerate(values):
        label = str(v.get("label", i))
        bundle = {_name(n, f"{where}[{label}]"): _check(str(n), x, base, f"{where}[{label}]")
                  for n, x in v.items() if n != "label"}
        bundles.append(bundle)
        labels.append(label)
    return GridAxis(name, tuple(bundles), tuple(labels))


def _mapping(doc: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = doc.get(key) or {}
    if not isinstance(value, Mapping):
        raise ParameterError(f"{key}: a mapping of parameter names, not a {type(value).__name__}")
    return dict(value)
