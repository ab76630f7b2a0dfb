"""gyro_analyze: metrics and figures of a recorded run, from the bag alone (no rclpy).

Reads a rosbag2 bag (mcap or sqlite3) with rosbags, decodes the loop's
fixed-layout messages in batches, rebuilds the run's configuration from the
``run_parameters`` the nodes published, and reports the tracking error, the
control effort and the estimates against the plant's true values.
"""

from __future__ import annotations

import argparse
import json
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
import yaml

from gyro_sim.config import LoopConfig
from gyro_sim.core_loop import Trajectory
from gyro_sim.metrics import format_summary, summarize, tracking_error
from gyro_sim.model import ESTIMATE_NAMES, to_vector
from gyro_sim.parameters import SCHEMA, SPECS, ParameterError, check_value
from gyro_sim.topics import CONTROL, ESTIMATES, PARAMETERS, STATE
from gyro_sim.trajectory import trajectory_from_raw

TIME_LABEL = "time t  [1/ω0 = 1 ms]"


class BagError(RuntimeError):
    """A path that is not a readable bag of a gyro_loop run; the message says why."""


@dataclass(frozen=True)
class RecordedRun:
    """A run as read back from its bag.

    Attributes:
        path: The bag directory.
        cfg: Configuration rebuilt from the recorded parameters.
        trajectory: The recorded trajectory (the steps present on every topic).
        parameters: {node: {parameter: value}} as each node published them.
        counts: Messages per topic.
        complete: True if the bag holds every step of the configured horizon.
    """

    path: Path
    cfg: LoopConfig
    trajectory: Trajectory
    parameters: dict[str, dict[str, Any]]
    counts: dict[str, int]
    complete: bool


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """Open a bag with rosbags' AnyReader; any read error becomes one BagError naming the bag.

    BagError and ParameterError raised by the caller's block pass through unchanged.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    try:
        with AnyReader([path]) as reader:
            yield reader
    except (BagError, ParameterError):
        raise
    except (AnyReaderError, ReaderError, OSError, ValueError, KeyError) as exc:
        raise BagError(f"{path}: cannot read the bag: {exc}") from None
    except Exception as exc:  # rosbags' storage readers raise assorted errors on corrupt files
        raise BagError(f"{path}: the bag is corrupt or truncated: {type(exc).__name__}: {exc}") from None


def read_raw(path: str | Path, topics: Iterable[str] | None = None) -> tuple[dict[str, list[bytes]], dict[str, str]]:
    """Return ({topic: raw CDR messages in bag order}, {topic: msgtype of every topic in the bag}).

    Args:
        path: The bag directory.
        topics: Read only these topics (default: all).

    Raises:
        BagError: if ``path`` is not a readable rosbag2 bag.
    """
    raw: dict[str, list[bytes]] = {}
    with open_bag(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        lists = {c.id: raw.setdefault(c.topic, []) for c in wanted}
        if wanted:
            for conn, _, data in reader.messages(connections=wanted):
                lists[conn.id].append(data if data.__class__ is bytes else bytes(data))
    return raw, types


def read_parameters(path: str | Path) -> dict[str, dict[str, Any]]:
    """{node: parameters} recorded in a bag, reading only ``run_parameters``.

    Raises:
        BagError: if the bag is unreadable or has no ``run_parameters``.
    """
    raw, _ = read_raw(path, [PARAMETERS])
    if not raw.get(PARAMETERS):
        raise BagError(f"{path}: the bag has no '{PARAMETERS}'")
    return recorded_parameters(raw[PARAMETERS])


def parameters_doc(raw: bytes) -> dict[str, Any]:
    """Decode one ``run_parameters`` message: {"node": name, "parameters": {…}}.

    The message is a std_msgs/String: 4-byte header, uint32 length (with NUL), UTF-8 YAML.
    """
    n = int.from_bytes(raw[4:8], "little")
    return yaml.safe_load(raw[8 : 8 + n - 1].decode())


def recorded_parameters(raw: list[bytes]) -> dict[str, dict[str, Any]]:
    """{node: parameters} from the ``run_parameters`` messages of a bag."""
    return {doc["node"]: doc["parameters"] for doc in map(parameters_doc, raw)}


def config_from_parameters(params: dict[str, dict[str, Any]]) -> LoopConfig:
    """Rebuild the run's configuration from every node's recorded parameters."""
    values = {s.name: s.default for s in SCHEMA}
    for node_params in params.values():
        for name, value in node_params.items():
            if name in SPECS:
                values[name] = check_value(SPECS[name], value)
    return LoopConfig.from_values(values)


def load_run(path: str | Path) -> RecordedRun:
    """Read a bag of a gyro_loop run.

    Raises:
        BagError: naming what is missing or unreadable.
    """
    path = Path(path)
    raw, types = read_raw(path)
    missing = [t for t in (PARAMETERS, STATE, CONTROL) if not raw.get(t)]
    if missing:
        raise BagError(f"{path}: the bag has no messages on {', '.join(repr(t) for t in missing)} "
                       f"(topics found: {sorted(types) or 'none'})")
    params = recorded_parameters(raw[PARAMETERS])
    try:
        cfg = config_from_parameters(params)
    except ParameterError as exc:
        raise BagError(f"{path}: recorded parameters are invalid: {exc}") from None
    if cfg.law.adaptive and not raw.get(ESTIMATES):
        raise BagError(f"{path}: law '{cfg.law.name}' is adaptive but the bag has no '{ESTIMATES}'")
    try:
        traj = trajectory_from_raw(raw, cfg, complete=False)
    except ValueError as exc:
        raise BagError(f"{path}: {exc}") from None
    counts = {t: len(v) for t, v in raw.items()}
    return RecordedRun(path, cfg, traj, params, counts, len(traj.time) == cfg.steps)


def _style(ax, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def _zoom_after_transient(ax, series: list[np.ndarray], true: float) -> None:
    """Limit y to the last three quarters of the run and the true value, so the
    convergence is visible; the clipped initial transient is noted on the axes."""
    tail = np.concatenate([s[len(s) // 4 :] for s in series] + [[true]])
    lo, hi = float(tail.min()), float(tail.max())
    pad = 0.15 * (hi - lo) or 0.05 * abs(true) or 1e-3
    full = np.concatenate(series)
    if full.min() < lo - pad or full.max() > hi + pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.text(0.01, 0.02, "initial transient clipped", transform=ax.transAxes, fontsize=7, color="0.4")


def _mark_step(axes, cfg: LoopConfig) -> None:
    if any(cfg.disturbance.step_amplitude):
        for ax in axes:
            ax.axvline(cfg.disturbance.step_time, color="0.5", ls=":", lw=1.0)
        axes[0].text(cfg.disturbance.step_time, 1.0, f" step d = {list(cfg.disturbance.step_amplitude)}",
                     transform=axes[0].get_xaxis_transform(), va="bottom", fontsize=8, color="0.3")


def plot_tracking(traj: Trajectory, cfg: LoopConfig, title: str = "Tracking errors",
                  compare: Trajectory | None = None, labels: tuple[str, str] = ("", "")):
    """Figure like the paper's Figs 3, 4, 7, 8, 9: e1 per axis, linear and |e1| on a log scale.

    ``compare`` (same reference) is drawn dashed in grey, named by ``labels[1]``.
    """
    import matplotlib.pyplot as plt

    e1 = tracking_error(traj, cfg)
    other = tracking_error(compare, cfg) if compare is not None else None
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True, constrained_layout=True)
    for i, axis in enumerate("xy"):
        axes[i].plot(traj.time, e1[:, i], lw=0.8, color=f"C{i}", label=labels[0] or None)
        if other is not None:
            axes[i].plot(compare.time, other[:, i], lw=0.8, ls="--", color="0.4", label=labels[1])
            axes[i].legend(loc="upper right", fontsize=8)
        _style(axes[i], f"e1,{axis} = {axis} − {axis}_d  [q0 = 1 µm]")
    for i, axis in enumerate("xy"):
        axes[2].semilogy(traj.time, np.maximum(np.abs(e1[:, i]), 1e-12), lw=0.6, color=f"C{i}", label=f"|e1,{axis}|")
    axes[2].legend(loc="upper right")
    _style(axes[2], "|e1|  [q0], log scale")
    axes[-1].set_xlabel(TIME_LABEL)
    _mark_step(axes, cfg)
    fig.suptitle(title)
    return fig


def plot_estimates(traj: Trajectory, cfg: LoopConfig, title: str = "Parameter estimates",
                   compare: Trajectory | None = None, labels: tuple[str, str] = ("estimate", "other")):
    """Figure like the paper's Figs 5 and 10: D̂, K̂ entries and Ω̂_z, true values dashed."""
    import matplotlib.pyplot as plt

    true = to_vector(cfg.plant)
    fig = plt.figure(figsize=(11, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 3)
    axes = [fig.add_subplot(grid[r, c]) for r in range(2) for c in range(3)] + [fig.add_subplot(grid[2, :])]
    omega0 = cfg.physical.omega0
    for i, (ax, name) in enumerate(zip(axes, ESTIMATE_NAMES)):
        scale = omega0 if name == "Omega_z" else 1.0
        series = [traj.estimates[:, i] * scale]
        ax.plot(traj.time, series[0], lw=0.9, label=labels[0])
        if compare is not None and compare.estimates is not None:
            series.append(compare.estimates[:, i] * scale)
            ax.plot(compare.time, series[1], lw=0.9, label=labels[1])
        ax.axhline(true[i] * scale, color="k", ls="--", lw=1.0, label="true (plant)")
        _zoom_after_transient(ax, series, true[i] * scale)
        pretty = {"Omega_z": "Ω̂_z  [rad/s]"}.get(name, f"{name[0]}̂_{name[2:]}  [non-dim]")
        _style(ax, pretty)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel(TIME_LABEL)
    for ax in axes[3:6]:
        ax.set_xlabel(TIME_LABEL)
    fig.suptitle(title)
    return fig


def plot_control(traj: Trajectory, title: str = "Control forces"):
    """Figure like the paper's Figs 6 and 11: u_x and u_y (a short-time inset shows the start)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    for i, axis in enumerate("xy"):
        axes[i].plot(traj.time, traj.control[:, i], lw=0.6, color=f"C{i}")
        peak = np.abs(traj.control[:, i]).max()
        _style(axes[i], f"u_{axis}  [non-dim force]")
        axes[i].set_title(f"peak |u_{axis}| = {peak:.4g}", fontsize=9, loc="right")
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(title)
    return fig


def analyze(path: str | Path, out: str | Path | None = None, compare: str | Path | None = None) -> dict[str, Any]:
    """Metrics of a bag; with ``out``, also write ``metrics.json`` and three PNG figures.

    With ``compare`` (another bag of the same reference, e.g. a re-estimation),
    also ``estimates_compare.png`` with both estimate trajectories.

    Returns:
        ``metrics.summarize`` of the recorded trajectory, plus ``bag`` facts.
    """
    run = load_run(path)
    metrics = summarize(run.trajectory, run.cfg)
    metrics["bag"] = {"path": str(run.path), "counts": run.counts, "complete": run.complete,
                      "law": run.cfg.law.name}
    if out is not None:
        import matplotlib.pyplot as plt

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        figs = {"tracking_error.png": plot_tracking(run.trajectory, run.cfg),
                "control.png": plot_control(run.trajectory)}
        if run.trajectory.estimates is not None:
            figs["estimates.png"] = plot_estimates(run.trajectory, run.cfg)
            if compare is not None:
                other = load_run(compare)
                figs["estimates_compare.png"] = plot_estimates(
                    run.trajectory, run.cfg, f"Estimates: {Path(path).name} vs {Path(compare).name}",
                    compare=other.trajectory, labels=(Path(path).name, Path(compare).name))
        for name, fig in figs.items():
            fig.savefig(out / name, dpi=110)
            plt.close(fig)
    return metrics


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_analyze``."""
    parser = argparse.ArgumentParser(prog="gyro_analyze", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory (mcap or sqlite3)")
    parser.add_argument("--out", type=Path, help="directory for metrics.json and the figures")
    parser.add_argument("--compare", type=Path, help="another bag whose estimates to draw beside (needs --out)")
    args = parser.parse_args(argv)
    try:
        metrics = analyze(args.bag, args.out, args.compare)
    except BagError as exc:
        print(f"gyro_analyze: error: {exc}", file=sys.stderr)
        return 1
    bag = metrics["bag"]
    status = "complete" if bag["complete"] else "INCOMPLETE (the run was stopped)"
    print(f"{bag['path']}: law '{bag['law']}', {metrics['steps']} steps, {status}; messages per topic {bag['counts']}")
    print(format_summary(metrics))
    if args.out:
        print(f"wrote {args.out}/metrics.json and figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
