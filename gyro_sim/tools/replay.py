"""gyro_replay: play a recorded run over ROS, or re-estimate it with other estimator parameters.

    gyro_replay BAG [--mode fast|realtime|lockstep] [--rate R] [--topics T …] [--start S] [--stop S]
    gyro_replay BAG --reestimate --out DIR [-p NAME=VALUE …]
    gyro_replay BAG --params-out FILE

The second form replays the bag's state (with its control and clock) in lockstep
into a fresh estimator_node that has the recorded parameters plus the ``-p``
overrides, records the result to DIR/bag, and writes DIR/estimates_compare.png
with the recorded and the new estimates. With no overrides the new estimates
equal the recorded ones bit for bit.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gyro_sim.bag.paths import nested, remove_earlier_bag
from gyro_sim.bag.reader import BagError, load_run, read_parameters
from gyro_sim.core.exit_codes import ExitCode
from gyro_sim.core.parameters import LOOP_TOPIC_NAMES, NODE_GROUPS, ParameterError, Value
from gyro_sim.core.yaml_text import load_yaml
from gyro_sim.graph import play, run_reestimation
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.tools.cli import OutputError, error, interruptible, output_file
from gyro_sim.tools.plots import plot_estimates


def parameter_file(recorded: dict[str, dict[str, Any]], path: Path) -> Path:
    """Write recorded parameters {group: parameters} as a ROS 2 parameter file, one block per loop node.

    The blocks are named as ``ros2 run`` names the nodes (``plant_node`` …), whatever the recording
    node was called (``gyro_simulate``'s documents are ``/gyro_simulate/plant`` …: they wrote ``{}``).
    """
    node_of = {group: node for node, group in NODE_GROUPS.items()}
    blocks = {node_of[group]: {"ros__parameters": params} for group, params in recorded.items() if group in node_of}
    path.write_text(yaml.safe_dump(blocks, sort_keys=False))
    return path


def parse_overrides(texts: list[str]) -> dict[str, Value]:
    """``NAME=VALUE`` strings (VALUE in YAML) → validated {name: value} of the estimator's parameters.

    A re-estimation replays the recorded state into a fresh estimator: only its parameters can act
    (``physical.omega_z`` or ``recorder.path`` were taken and passed over without a word).

    Raises:
        ParameterError: on an unknown name, a bad value, or a parameter not of the estimator.
    """
    pairs = []
    for name, _, value in (t.partition("=") for t in texts):
        try:
            pairs.append((name, load_yaml(value)))
        except yaml.YAMLError as exc:  # e.g. a tag: !!python/object is never constructed
            raise ParameterError(f"-p {name}={value}: not a YAML value ({' '.join(str(exc).split())})") from None
    checked = SCHEMA.resolve(pairs)
    for name, _ in pairs:
        group = SCHEMA.specs[name].group
        if group != "estimator":
            nodes = "every node of the loop (shared)" if group == "shared" else f"the {group} node"
            raise ParameterError(f"-p {name}: a parameter of {nodes}, which a re-estimation does not run anew (it "
                                 "replays the recorded messages into a fresh estimator); allowed: the estimator's, "
                                 "e.g. adaptation.gamma_omega, estimator.method")
    return {name: checked[name] for name, _ in pairs}


def output_directory(out: Path, force: bool) -> None:
    """Check (and create) an output directory before any work: writable, and empty unless ``force``.

    Raises:
        ParameterError: naming the directory and what to do.
    """
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ParameterError(f"--out {out}: not empty (its bag and figures would be replaced); choose another "
                             "directory or add --force")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out {out}: cannot create it: {exc.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {out}: not writable")


def reestimate(bag: Path, out: Path, overrides: dict[str, Value], force: bool = False) -> tuple[Path, dict[str, Any]]:
    """Replay ``bag`` into a fresh estimator with ``overrides``; return (new bag, summary).

    ``out`` must be empty unless ``force`` (then its bag is replaced).
    """
    import matplotlib.pyplot as plt

    if nested(out, bag):
        raise ParameterError(f"--out {out} is where the source bag {bag} lies (is, holds or lies in it): its files "
                             "would be written into the bag; choose a directory outside it")
    recorded = load_run(bag)
    if not recorded.complete or recorded.trajectory.estimates is None:
        raise BagError(f"{bag}: the bag is incomplete or has no estimates; re-estimation needs every step")
    output_directory(out, force)
    new_bag = out / "bag"
    remove_earlier_bag(new_bag, keep=bag)  # before anything is written; only with force (else --out is empty)
    params = parameter_file(recorded.group_parameters, out / "recorded_parameters.yaml")
    codes = run_reestimation(bag, params, new_bag, overrides, pick_off=recorded.cfg.readout is not None)
    if any(codes.values()):
        raise RuntimeError(f"re-estimation failed: exit codes {codes}")
    new = load_run(new_bag)
    assert new.trajectory.estimates is not None  # the estimator ran
    label = ", ".join(f"{k} = {v}" for k, v in overrides.items()) or "same gains"
    fig = plot_estimates(new.trajectory, new.cfg, f"Re-estimation from {bag.name}: {label}",
                         compare=recorded.trajectory, labels=(f"re-estimated ({label})", "recorded"))
    fig.savefig(out / "estimates_compare.png", dpi=100)
    plt.close(fig)
    summary = {
        "identical": bool(np.array_equal(new.trajectory.estimates, recorded.trajectory.estimates)),
        "recorded_omega_z_rad_s": float(recorded.trajectory.estimates[-1, 6] * recorded.cfg.physical.omega0),
        "new_omega_z_rad_s": float(new.trajectory.estimates[-1, 6] * new.cfg.physical.omega0),
        "true_omega_z_rad_s": float(new.cfg.physical.omega_z),
    }
    return new_bag, summary


@interruptible("gyro_replay")
def main(argv: list[str] | None = None) -> int:
    """Entry point of ``gyro_replay``."""
    parser = argparse.ArgumentParser(prog="gyro_replay", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--mode", choices=("fast", "realtime", "lockstep"), default="realtime")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="realtime: sim seconds per wall second (stamps are physical time: 1e-3 plays 1 ms in 1 s)")
    parser.add_argument("--topics", nargs="*", default=LOOP_TOPIC_NAMES)
    parser.add_argument("--start", type=float, default=0.0, help="first sim time [s]")
    parser.add_argument("--stop", type=float, default=-1.0, help="last sim time [s]")
    parser.add_argument("--reestimate", action="store_true", help="replay into a fresh estimator")
    parser.add_argument("--out", type=Path, default=Path("out/reestimate"))
    parser.add_argument("--force", action="store_true",
                        help="--reestimate into a non-empty --out, replacing its bag; --params-out over a file")
    parser.add_argument("-p", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                        help="estimator parameter for --reestimate, e.g. adaptation.gamma_omega=10.0")
    parser.add_argument("--params-out", type=Path, help="write the recorded parameters as a ROS parameter file")
    args = parser.parse_args(argv)
    try:
        if args.params_out:
            output_file(args.params_out, "--params-out", force=args.force, bag=args.bag)
            recorded = read_parameters(args.bag)
            try:
                written = parameter_file(recorded, args.params_out)
            except OSError as exc:
                raise ParameterError(f"--params-out {args.params_out}: cannot write it: {exc.strerror}") from None
            print(f"wrote {written}")
            return ExitCode.OK
        if args.reestimate:
            new_bag, summary = reestimate(args.bag, args.out, parse_overrides(args.overrides), args.force)
            print(f"new bag {new_bag}; figure {args.out / 'estimates_compare.png'}")
            print(f"final Ω̂: recorded {summary['recorded_omega_z_rad_s']:.4f} rad/s, re-estimated "
                  f"{summary['new_omega_z_rad_s']:.4f} rad/s (true {summary['true_omega_z_rad_s']:.4f}); "
                  f"identical to the recording: {summary['identical']}")
            return ExitCode.OK
        return play(args.bag, mode=args.mode, rate=args.rate, topics=args.topics, start_time=args.start,
                    stop_time=args.stop)
    except (BagError, ParameterError, OutputError) as exc:
        return error("gyro_replay", exc, ExitCode.BAD_INPUT)
    except RuntimeError as exc:
        return error("gyro_replay", exc, ExitCode.FAILURE)


if __name__ == "__main__":
    raise SystemExit(main())
