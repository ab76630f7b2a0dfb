"""Soak: 200,000 steps through the graph, memory and completeness (not a test).

Plant, controller, estimator and recorder run as four processes (as `ros2 run`
starts them), the recorder writing an mcap bag. VmRSS of every process is sampled
from /proc once a second; the bag is then read back and checked for one message
per step, in order, on every loop topic. Prints RSS at start (after step 1,000)
and at the end, and the growth.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
NODES = ("recorder_node", "plant_node", "controller_node", "estimator_node")


def rss_mib(pid: int) -> float:
    """Resident set size of a process [MiB]."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000)
    args = parser.parse_args()
    from ament_index_python.packages import get_package_prefix

    from gyro_sim.bag.reader import load_run

    lib = Path(get_package_prefix("gyro_loop")) / "lib" / "gyro_loop"
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "soak"
        extra = Path(tmp) / "soak.yaml"
        extra.write_text(yaml.safe_dump({
            "/**": {"ros__parameters": {"horizon": args.steps * 1e-3, "disturbance.noise_std": 1.0}},
            "plant_node": {"ros__parameters": {"lockstep.subscribers": 3, "lockstep.recorder_window": 48}},
            "recorder_node": {"ros__parameters": {"recorder.path": str(bag)}},
        }))
        procs = {n: subprocess.Popen([str(lib / n), "--ros-args", "--params-file", str(CONFIG),
                                      "--params-file", str(extra)], stderr=subprocess.PIPE, text=True)
                 for n in NODES}
        t0 = time.monotonic()
        samples: dict[str, list[float]] = {n: [] for n in NODES}
        while any(p.poll() is None for p in procs.values()):
            for n, p in procs.items():
                if p.poll() is None:
                    samples[n].append(rss_mib(p.pid))
            elapsed = time.monotonic() - t0
            if int(elapsed) % 10 == 0:
                print(f"  {elapsed:5.0f} s  RSS " + ", ".join(f"{n} {s[-1]:.1f}" for n, s in samples.items() if s),
                      file=sys.stderr, flush=True)
            time.sleep(1.0)
        wall = time.monotonic() - t0
        codes = {n: p.returncode for n, p in procs.items()}
        errors = {n: p.stderr.read()[-2000:] for n, p in procs.items() if p.returncode}
        run = load_run(bag)
        counts = {t: run.counts.get(t, 0) for t in ("state", "estimates", "control", "/clock")}
    first = {n: s[min(3, len(s) - 1)] for n, s in samples.items()}
    last = {n: s[-1] for n, s in samples.items()}
    result = {"steps": args.steps, "wall_s": wall, "exit_codes": codes, "counts": counts,
              "complete": run.complete, "rss_start_mib": first, "rss_end_mib": last}
    print(json.dumps(result, indent=2))
    print(f"\n{args.steps} steps in {wall:.0f} s ({args.steps / wall:.0f} steps/s incl. start-up); "
          f"exit codes {codes}; bag complete: {run.complete}, counts {counts}")
    for n in NODES:
        print(f"  {n:16s} RSS {first[n]:6.1f} MiB after start -> {last[n]:6.1f} MiB at the end "
              f"({last[n] - first[n]:+.1f} MiB)")
    if errors:
        print(errors, file=sys.stderr)
    return 0 if run.complete and not errors else 1


if __name__ == "__main__":
    raise SystemExit(main())
