"""Benchmark: every node's RSS over a long run through the graph, four processes (not a test).

Plant, controller, estimator and recorder (no bag: a process recorder keeps nothing) run
``--steps`` steps (default 2,000,000) started like `ros2 run` with only the params file;
/proc/<pid>/status VmRSS of each is sampled every second. Prints RSS at start (after 5 % of
the wall time), middle and end, per node [MiB]: flat in the steps (the disturbance is drawn in
blocks; a whole-run table would be 16 bytes a step).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "abc.yaml"
NODES = ("recorder_node", "plant_node", "controller_node", "estimator_node")


def rss_mib(pid: int) -> float:
    """VmRSS of a process [MiB] (NaN once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2_000_000)
    args = parser.parse_args()
    prefix = Path(os.environ.get("AMENT_PREFIX_PATH", sys.prefix).split(":")[0])
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", str(150 + os.getpid() % 80)))
    with tempfile.TemporaryDirectory() as tmp:
        extra = Path(tmp) / "long.yaml"
        extra.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"horizon": args.steps * 1e-3}}}))
        procs = {n: subprocess.Popen([str(prefix / "lib" / "gyro_loop" / n), "--ros-args", "--params-file",
                                      str(CONFIG), "--params-file", str(extra)], env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                 for n in NODES}
        t0 = time.monotonic()
        samples: list[tuple[float, dict[str, float]]] = []
        while any(p.poll() is None for p in procs.values()):
            samples.append((time.monotonic() - t0, {n: rss_mib(p.pid) for n, p in procs.items()}))
            time.sleep(1.0)
        wall = time.monotonic() - t0
        codes = {n: p.wait() for n, p in procs.items()}
        errs = {n: p.stderr.read() if p.stderr else "" for n, p in procs.items()}
    if any(codes.values()):
        print(json.dumps({"exit_codes": codes, "stderr": errs}, indent=1))
        return 1
    running = [s for s in samples if all(v == v for v in s[1].values())]  # every node still there
    picks = {"start": running[max(1, len(running) // 20)], "middle": running[len(running) // 2],
             "end": running[-1]}
    print(f"{args.steps:,} steps through four processes in {wall:.0f} s ({args.steps / wall:,.0f} steps/s)")
    print(f"{'RSS [MiB]':18s}" + "".join(f"{n:>17s}" for n in NODES))
    for label, (t, rss) in picks.items():
        print(f"{label + f' ({t:.0f} s)':18s}" + "".join(f"{rss[n]:17.1f}" for n in NODES))
    print(json.dumps({k: {"t": t, **rss} for k, (t, rss) in picks.items()}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
