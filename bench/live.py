"""gyro_node live, as a robot would use it: its 'imu' rate, latency and lag on wall time (not a test).

Each configuration runs ``gyro_node`` in its own process (as ``ros2 run`` starts it) for ``--seconds`` of
wall time; a separate probe process's node subscribes to ``imu`` and ``/diagnostics`` and measures, after
``--settle`` s (the kernels' load and the first blocks): the message rate against ``imu.rate``, the latency
receipt − stamp (p50, p99, max), the gaps between stamps, and the node's own ``behind_s``,
``real_time_factor`` and ``capacity`` (clock time it advances per second of its compute). Prints one row per
configuration and a JSON line.

    .venv/bin/python -P bench/live.py --seconds 60
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / "config"
RUNS = {
    "abc+gradient z": ([CONFIG / "abc.yaml"], []),
    "abc+gradient xyz": ([CONFIG / "abc.yaml"], ["-p", "gyro.axes:=['x', 'y', 'z']"]),
    "ftr 300 K z": ([CONFIG / "abc.yaml", CONFIG / "ftr.yaml"], ["-p", "noise.temperature:=300.0"]),
    "ftr 300 K xyz": ([CONFIG / "abc.yaml", CONFIG / "ftr.yaml"], ["-p", "noise.temperature:=300.0",
                                                                   "-p", "gyro.axes:=['x', 'y', 'z']"]),
    "ftr good pick-off z": ([CONFIG / "abc.yaml", CONFIG / "gyros" / "good_front_end.yaml",
                             CONFIG / "ftr_pickoff.yaml"], []),
    "ftr good pick-off xyz": ([CONFIG / "abc.yaml", CONFIG / "gyros" / "good_front_end.yaml",
                               CONFIG / "ftr_pickoff.yaml"], ["-p", "gyro.axes:=['x', 'y', 'z']"]),
    "least squares 300 K z": ([CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml"], []),
    "least squares 300 K xyz": ([CONFIG / "abc.yaml", CONFIG / "gyros" / "paper_300k.yaml"],
                                ["-p", "gyro.axes:=['x', 'y', 'z']"]),
}


def probe(seconds: float, settle: float, rate: float) -> dict[str, float]:
    """Listen to 'imu' and '/diagnostics' for ``seconds``; the statistics after ``settle``."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu

    from gyro_sim.gyro_node import IMU_QOS

    rclpy.init()
    node = rclpy.create_node("live_probe")
    got: list[tuple[int, int]] = []
    diag: list[dict[str, str]] = []
    node.create_subscription(Imu, "imu", lambda m: got.append((time.time_ns(), m.header.stamp.sec * 10**9
                                                               + m.header.stamp.nanosec)), IMU_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diag.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status if s.name == "gyro_loop: gyro_node"), 10)
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.shutdown()
    t0 = got[0][0] + settle * 1e9 if got else 0
    kept = [(r, s) for r, s in got if r >= t0]
    if len(kept) < 2:
        return {"messages": float(len(got))}
    received = np.array([r for r, _ in kept], dtype=np.int64)
    stamps = np.array([s for _, s in kept], dtype=np.int64)
    latency_ms = (received - stamps) / 1e6
    span_s = (received[-1] - received[0]) / 1e9
    late = [d for d in diag[-int(seconds - settle):]] or [{}]
    return {
        "messages": float(len(kept)), "rate_hz": (len(kept) - 1) / span_s,
        "rate_error": (len(kept) - 1) / span_s / rate - 1,
        "latency_p50_ms": float(np.percentile(latency_ms, 50)), "latency_p99_ms": float(np.percentile(latency_ms, 99)),
        "latency_max_ms": float(latency_ms.max()), "stamp_gaps": float(len(set(np.diff(stamps).tolist()))),
        "behind_s": max(float(d.get("behind_s", "nan")) for d in late),
        "real_time_factor": float(np.median([float(d.get("real_time_factor", "nan")) for d in late])),
        "capacity": float(np.median([float(d.get("capacity", "nan")) for d in late])),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="wall time each configuration runs")
    parser.add_argument("--settle", type=float, default=5.0, help="seconds left out at the start")
    parser.add_argument("--rate", type=float, default=400.0, help="imu.rate [Hz]")
    parser.add_argument("--runs", nargs="*", default=list(RUNS), choices=list(RUNS))
    parser.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        print(json.dumps(probe(args.seconds, args.settle, args.rate)))
        return 0
    exe = Path(sys.prefix) / "lib" / "gyro_loop" / "gyro_node"  # where `make` installs it
    env = {**os.environ, "ROS_DOMAIN_ID": str(random.randint(100, 200)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    results = {}
    print(f"{'configuration':24s} {'rate Hz':>9s} {'error':>8s} {'p50 ms':>7s} {'p99 ms':>7s} {'max ms':>7s} "
          f"{'gaps':>4s} {'behind s':>8s} {'RTF':>6s} {'capacity':>8s}")
    for name in args.runs:
        files, extra = RUNS[name]
        cmd = [str(exe), "--ros-args", *[a for f in files for a in ("--params-file", str(f))],
               "-p", f"imu.rate:={args.rate}", *extra]
        gyro = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            out = subprocess.run([sys.executable, "-P", __file__, "--probe", "--seconds", str(args.seconds),
                                  "--settle", str(args.settle), "--rate", str(args.rate)], env=env,
                                 capture_output=True, text=True, timeout=args.seconds + 120)
        finally:
            gyro.terminate()
            try:
                _, err = gyro.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                gyro.kill()
                _, err = gyro.communicate()
        r = json.loads(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else {"error": out.stderr[-500:]}
        results[name] = r
        if "rate_hz" not in r:
            print(f"{name:24s} failed: {r}; gyro_node: {err[-500:]}")
            continue
        print(f"{name:24s} {r['rate_hz']:9.2f} {100 * r['rate_error']:7.2f}% {r['latency_p50_ms']:7.2f} "
              f"{r['latency_p99_ms']:7.2f} {r['latency_max_ms']:7.1f} {r['stamp_gaps']:4.0f} {r['behind_s']:8.3f} "
              f"{r['real_time_factor']:6.3f} {r['capacity']:8.2f}", flush=True)
    print(json.dumps({"seconds": args.seconds, "imu_rate": args.rate, "results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
