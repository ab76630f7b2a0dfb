"""Benchmark: closed-loop steps/s of the real ABC graph (not part of the test suite).

Side by side, in one invocation: the pure loop on the compiled core; the graph in one process on
rclpy's default SingleThreadedExecutor; the graph in one process on the
EventsExecutor (the default path); and plant, controller and estimator in three
processes started as `ros2 run` starts them. Each configuration runs in a fresh
process, median of ``--repeat`` runs of ``--steps`` steps; peak RSS per process
from the kernel (wait4). Writes bench/results.json.

The graph's steps/s are timed from step 0 to the last step (no start-up or
discovery). In one process the recorder that collects the trajectory is part of
the run; across processes the loop runs alone ("three", timed by the plant) and
with a recorder in a fourth process ("three+recorder", timed by the recorder).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
MODES = ("core", "single", "events", "three", "three+profile", "three+1core", "three+profile+1core",
         "three+recorder")
PROFILE = "fastdds_lockstep.xml"  # in share/gyro_loop/config: heartbeats every 100 ms, not with each sample


def run_one(mode: str, steps: int) -> dict:
    """Run one configuration in this process; return steps/s and peak RSS [MiB]."""
    overrides = {"horizon": steps * 1e-3}
    if mode == "core":
        from gyro_sim.loop.config import LoopConfig
        from gyro_sim.loop.simulate import simulate

        cfg = LoopConfig.from_files(CONFIG, overrides=overrides)
        t0 = time.perf_counter()
        simulate(cfg)
        rate = steps / (time.perf_counter() - t0)
        return {"steps_per_s": rate, "rss_mib": {"core": _self_rss()}}
    if mode in ("single", "events"):
        from gyro_sim.graph import run_graph

        run = run_graph([CONFIG], overrides=overrides, executor=mode)
        return {"steps_per_s": run.steps_per_second, "rss_mib": {"graph": _self_rss()}}
    return _run_three(steps, recorder=mode == "three+recorder", profile="profile" in mode, one_core="1core" in mode)


def _self_rss() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _run_three(steps: int, recorder: bool, profile: bool = False, one_core: bool = False) -> dict:
    """Plant, controller, estimator as processes; with ``recorder``, a recorder in this process.

    Without the recorder the rate is the plant's own (logged at its end, step 0 to N). ``profile``
    gives the nodes the shipped Fast DDS profile; ``one_core`` pins all three to CPU 0 (taskset).
    """
    import re

    import yaml
    from ament_index_python.packages import get_package_prefix

    from gyro_sim.graph import record

    prefix = Path(get_package_prefix("gyro_loop"))
    with tempfile.TemporaryDirectory() as tmp:
        extra = Path(tmp) / "three.yaml"
        extra.write_text(yaml.safe_dump({
            "/**": {"ros__parameters": {"horizon": steps * 1e-3}},
            "plant_node": {"ros__parameters": {"lockstep.subscribers": 3 if recorder else 2,
                                               "lockstep.recorder_window": 48 if recorder else 0}},
        }))
        procs = {}
        env = dict(os.environ)
        if profile:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(prefix / "share" / "gyro_loop" / "config" / PROFILE)
        for exe in ("plant_node", "controller_node", "estimator_node"):
            cmd = ["taskset", "-c", "0"] if one_core else []
            cmd += [str(prefix / "lib" / "gyro_loop" / exe), "--ros-args",
                    "--params-file", str(CONFIG), "--params-file", str(extra)]
            procs[exe] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        rec = record([CONFIG, extra], timeout=600) if recorder else None
        rss = {}
        for name, p in procs.items():
            _, status, usage = os.wait4(p.pid, 0)
            p.returncode = os.waitstatus_to_exitcode(status)
            if p.returncode != 0:
                raise RuntimeError(f"{name} exited {p.returncode}: {p.stderr.read().decode()}")
            rss[name] = usage.ru_maxrss / 1024
            if name == "plant_node":
                plant_log = p.stderr.read().decode()
        if rec is None:
            rate = float(re.search(r"= (\d+) steps/s", plant_log).group(1))
        else:
            rss["recorder (bench process)"] = _self_rss()
            rate = (steps - 1) / (rec.last_at - rec.first_at)
        return {"steps_per_s": rate, "rss_mib": rss}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--mode", choices=MODES, help="run one configuration once (internal)")
    parser.add_argument("--modes", nargs="*", choices=MODES, default=list(MODES))
    args = parser.parse_args()
    if args.mode:
        print(json.dumps(run_one(args.mode, args.steps)))
        return 0
    # Rounds interleave the configurations, so that a drift of the shared machine's speed
    # (±30 % within minutes) spreads over all of them instead of favouring one.
    runs: dict[str, list[dict]] = {mode: [] for mode in args.modes}
    for i in range(args.repeat):
        for mode in args.modes:
            out = subprocess.run([sys.executable, __file__, "--mode", mode, "--steps", str(args.steps)],
                                 capture_output=True, text=True, check=True)
            runs[mode].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"  round {i + 1} {mode:20s} {runs[mode][-1]['steps_per_s']:9,.0f} steps/s", file=sys.stderr,
                  flush=True)
    results = {}
    for mode, rs in runs.items():
        rates = [r["steps_per_s"] for r in rs]
        results[mode] = {"median_steps_per_s": statistics.median(rates), "runs": rates,
                         "peak_rss_mib": {k: max(r["rss_mib"][k] for r in rs) for k in rs[0]["rss_mib"]}}
    core = results.get("core", {}).get("median_steps_per_s")
    labels = {"core": "pure loop (compiled core)", "single": "1 process, SingleThreadedExecutor",
              "events": "1 process, EventsExecutor (default)", "three": "3 processes, EventsExecutor",
              "three+profile": "3 processes, Fast DDS lockstep profile", "three+1core": "3 processes on one core",
              "three+profile+1core": "3 processes, profile, one core",
              "three+recorder": "3 processes + recorder process"}
    print(f"\n{args.steps} steps, median of {args.repeat}")
    head = f"{'configuration':38s} {'steps/s':>10s} {'min-max':>15s} {'us/step':>8s} {'graph/core':>11s}"
    print(f"{head}  peak RSS [MiB]")
    for mode, r in results.items():
        rate = r["median_steps_per_s"]
        ratio = f"{rate / core:11.3f}" if core else f"{'':11s}"
        rss = ", ".join(f"{k} {v:.0f}" for k, v in r["peak_rss_mib"].items())
        spread = f"{min(r['runs']):,.0f}-{max(r['runs']):,.0f}"
        print(f"{labels[mode]:38s} {rate:10,.0f} {spread:>15s} {1e6 / rate:8.1f} {ratio}  {rss}")
    Path(__file__).with_name("results.json").write_text(json.dumps({"steps": args.steps, "results": results},
                                                                   indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
