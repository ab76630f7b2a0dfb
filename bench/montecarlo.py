"""Benchmark: the Monte Carlo batch core against the scalar core, Dask speed-up, memory (not a test).

1. member-steps/s of ``simulate_batch`` for N = 1, 10, 100, 1,000 (gradient law, noisy ABC),
   interleaved with the scalar ``simulate`` in the same run, median of ``--repeat`` passes;
2. the same study (``--members`` × 40,000 steps, chunks of 250) on one thread, on two threads of this
   process (the default engine), on a running 2-worker LocalCluster whose workers have loaded the
   kernels (a small study first), and on a LocalCluster started for it;
3. peak RSS of one process running the study in chunks, for N × steps growing 16-fold;
4. ``gyro_montecarlo`` from the command line: 1,000 members × 40,000 steps, wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from gyro_sim.loop.batch import simulate_batch
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.montecarlo.run import Engine, run_study
from gyro_sim.montecarlo.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "abc.yaml"


def spec_doc(members: int, horizon: float) -> dict[str, object]:
    """The robustness draws of the study, ABC + gradient law."""
    draws = {f"variation.{n}": {"uniform": [-0.2, 0.2]} for n in ("k_xx", "k_yy", "k_xy", "d_xx", "d_yy", "d_xy")}
    return {"base": [str(CONFIG)], "seed": 1, "members": members,
            "fixed": {"horizon": horizon, "disturbance.noise_std": 1.0, "variation.spring": 0.0,
                      "variation.damping": 0.0, "variation.coupling": 0.0},
            "draw": draws | {"disturbance.seed": {"integers": [0, 2**31 - 1]}}}


def core_speed(repeat: int) -> dict[int, dict[str, float]]:
    """Median member-steps/s of the batch core per N, and of the scalar core in the same passes."""
    steps = 2000
    out: dict[int, dict[str, float]] = {}
    for n in (1, 10, 100, 1000):
        cfgs = [LoopConfig.from_files(CONFIG, overrides={"horizon": steps * 1e-3, "disturbance.noise_std": 1.0,
                                                         "disturbance.seed": s}) for s in range(n)]
        batch, scalar = [], []
        for _ in range(repeat):
            t = time.perf_counter()
            simulate_batch(cfgs)
            batch.append(n * steps / (time.perf_counter() - t))
            t = time.perf_counter()
            simulate(cfgs[0])
            scalar.append(steps / (time.perf_counter() - t))
        out[n] = {"batch": statistics.median(batch), "batch_min": min(batch), "batch_max": max(batch),
                  "scalar": statistics.median(scalar)}
    return out


def child_peak_rss(members: int, horizon: float, chunk: int) -> float:
    """Peak RSS [MiB] of a fresh process that runs the study in this process, chunks of ``chunk``."""
    code = (f"import resource, sys; sys.path.insert(0, {str(ROOT)!r}); from bench.montecarlo import spec_doc; "
            "from gyro_sim.montecarlo.spec import parse_spec; from gyro_sim.montecarlo.run import run_study; "
            f"from pathlib import Path; run_study(parse_spec(spec_doc({members}, {horizon!r}), Path('.')), "
            f"chunk={chunk}); print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return int(out.stdout.split()[-1]) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--members", type=int, default=2000, help="members of the Dask speed-up study")
    parser.add_argument("--skip-cli", action="store_true", help="skip the 1,000 × 40,000 command-line run")
    args = parser.parse_args()
    results: dict[str, object] = {}

    speed = core_speed(args.repeat)
    print(f"batch core vs scalar core (gradient law, 2,000 steps, median of {args.repeat} interleaved passes)")
    print(f"{'N':>6s} {'batch [member-steps/s]':>24s} {'spread':>22s} {'scalar [steps/s]':>18s} {'ratio':>7s}")
    for n, s in speed.items():
        print(f"{n:6d} {s['batch']:24,.0f} {s['batch_min']:10,.0f}-{s['batch_max']:<11,.0f} {s['scalar']:18,.0f} "
              f"{s['batch'] / s['scalar']:6.1f}x")
    results["core"] = speed

    from dask.distributed import LocalCluster

    spec = parse_spec(spec_doc(args.members, 40.0), Path("."))
    labels = ("1 thread", "2 threads", "LocalCluster 2 workers")
    walls: dict[str, list[float]] = {label: [] for label in (*labels, "LocalCluster with start-up")}

    def timed(label: str, engine: Engine) -> None:
        t = time.perf_counter()
        run_study(spec, engine)
        walls[label].append(time.perf_counter() - t)

    for _ in range(args.repeat):  # threads first, with no cluster idling beside them
        timed("1 thread", Engine(1))
        timed("2 threads", Engine(2))
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster:
        # Each worker imports numba and loads the kernels at its first task (~1-3 s): not the study's speed.
        run_study(parse_spec(spec_doc(8, 0.1), Path(".")), Engine(scheduler=cluster.scheduler_address), chunk=1)
        for _ in range(args.repeat):
            timed("1 thread", Engine(1))
            timed("LocalCluster 2 workers", Engine(scheduler=cluster.scheduler_address))
    t = time.perf_counter()
    run_study(spec, Engine(2, processes=True))
    walls["LocalCluster with start-up"].append(time.perf_counter() - t)
    one = statistics.median(walls["1 thread"])
    print(f"\n{args.members} members x 40,000 steps, median of {args.repeat} interleaved with 1 thread (speed-up "
          "against 1 thread's median, spread):")
    for label in labels:
        w = walls[label]
        print(f"  {label:24s} {statistics.median(w):6.2f} s  {one / statistics.median(w):5.2f}x "
              f"({min(walls['1 thread']) / max(w):.2f}-{max(walls['1 thread']) / min(w):.2f})")
    print(f"  {'LocalCluster started':24s} {walls['LocalCluster with start-up'][0]:6.2f} s")
    results["study"] = {"all": walls, **{label: statistics.median(walls[label]) for label in labels}}

    print("\npeak RSS of one process running a study in chunks of 250 (bounded by the chunk, not N x steps):")
    rss = {}
    for members, horizon in ((250, 10.0), (250, 40.0), (1000, 40.0)):
        rss[f"{members}x{int(horizon * 1000)}"] = peak = child_peak_rss(members, horizon, 250)
        print(f"  {members:5d} members x {int(horizon * 1000):6,d} steps: {peak:7.1f} MiB")
    results["rss_mib"] = rss

    if not args.skip_cli:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "spec.yaml"
            path.write_text(yaml.safe_dump(spec_doc(1000, 40.0)))
            tool = Path(sys.prefix) / "lib" / "gyro_loop" / "gyro_montecarlo"
            t = time.perf_counter()
            subprocess.run([str(tool), str(path), "--out", str(Path(tmp) / "out")], check=True,
                           stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t
        print(f"\ngyro_montecarlo, 1,000 members x 40,000 steps, default workers: {wall:.1f} s wall")
        results["cli_1000x40000_s"] = wall
    Path(__file__).with_name("montecarlo_results.json").write_text(json.dumps(results, default=float, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
