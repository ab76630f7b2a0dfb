"""Benchmark: decoding a recorded bag of >= 100,000 steps (not part of the test suite).

Records one ABC run through the graph into an mcap and a sqlite3 bag, then times
per storage: (1) reading the raw messages with rosbags, (2) our batch decode of
the fixed layouts, (3) the whole ``load_run``, and (4) rosbags' generic
``deserialize`` of every message of the same bag. Prints msgs/s.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from rosbags.highlevel import AnyReader

from gyro_sim.bag.reader import load_run, read_raw
from gyro_sim.bag.trajectory import trajectory_from_raw
from gyro_sim.graph import run_graph
from gyro_sim.loop.config import LoopConfig

CONFIG = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"


def best_of(n: int, fn):
    """Smallest wall time of n calls and the last result."""
    best, result = float("inf"), None
    for _ in range(n):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    overrides = {"horizon": args.steps * 1e-3}
    cfg = LoopConfig.from_files(CONFIG, overrides=overrides)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ("mcap", "sqlite3"):
            bag = Path(tmp) / storage
            print(f"recording {args.steps} steps to {storage} ...", file=sys.stderr, flush=True)
            run_graph([CONFIG], overrides=overrides, bag=bag, storage=storage)
            t_read, (raw, _) = best_of(args.repeat, lambda bag=bag: read_raw(bag))
            n = sum(len(v) for v in raw.values())
            loop_msgs = sum(len(raw[t]) for t in ("state", "control", "estimates"))
            t_decode, _ = best_of(args.repeat, lambda raw=raw: trajectory_from_raw(raw, cfg))
            t_load, _ = best_of(args.repeat, lambda bag=bag: load_run(bag))

            def generic(bag=bag):
                with AnyReader([bag]) as reader:
                    for conn, _, data in reader.messages():
                        reader.deserialize(data, conn.msgtype)

            t_generic, _ = best_of(1, generic)
            rows.append({"storage": storage, "messages": n,
                         "read_raw_msgs_per_s": n / t_read,
                         "batch_decode_msgs_per_s": loop_msgs / t_decode,
                         "load_run_msgs_per_s": n / t_load,
                         "rosbags_generic_msgs_per_s": n / t_generic})
    print(f"{'storage':8s} {'messages':>9s} {'read raw':>12s} {'our decode':>12s} {'load_run':>12s} "
          f"{'rosbags generic':>16s}   (msgs/s, best of {args.repeat})")
    for r in rows:
        print(f"{r['storage']:8s} {r['messages']:9d} {r['read_raw_msgs_per_s']:12,.0f} "
              f"{r['batch_decode_msgs_per_s']:12,.0f} {r['load_run_msgs_per_s']:12,.0f} "
              f"{r['rosbags_generic_msgs_per_s']:16,.0f}")
    out = Path(__file__).with_name("analysis_results.json")
    out.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
