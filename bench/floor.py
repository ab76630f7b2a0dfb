"""Benchmark: the transport's floor for the loop across three processes (not part of the test suite).

The same lockstep as plant_node, controller_node and estimator_node (state → controller and
estimator; estimates one step ahead → controller; control → plant), over the same QoS, with
callbacks that only read a step number and publish: what rclpy's EventsExecutor and Fast DDS
cost a step on this machine, whatever the nodes compute. Side by side, rounds interleaved, median
of ``--repeat``: three processes on both cores and on CPU 0 (taskset), the three nodes in one
process, the pure core loop (the real math, for the "graph / core" ratio), and the real graph in
one process and in three (``bench/loop.py``'s modes ``events`` and ``three``), each as a ratio to
its floor.

    python bench/floor.py [--steps 10000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path

ROLES = ("controller", "estimator", "plant")


def _roles(context, roles: tuple[str, ...], steps: int):  # noqa: ANN001, ANN202 - bench code
    """Nodes for ``roles`` in ``context``; returns (nodes, done flags, plant times, start step 0)."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from gyro_sim.ros.qos import LOOP_QOS

    # 12 bytes, a CDR header and a step number: raw subscriptions never deserialise it
    pack, unpack = struct.Struct("<4xQ").pack, struct.Struct("<4xQ").unpack
    nodes, done, times, start = [], {}, [0.0, 0.0], [lambda: None]
    for role in roles:
        n = rclpy.create_node(f"floor_{role}", context=context)
        nodes.append(n)
        done[role] = False

        def publisher(topic: str, n=n):  # noqa: ANN001, ANN202
            return n.create_publisher(Float64MultiArray, topic, LOOP_QOS).handle.publish_raw

        def subscribe(topic: str, callback, n=n) -> None:  # noqa: ANN001
            n.create_subscription(Float64MultiArray, topic, lambda raw: callback(unpack(raw[:12])[0]), LOOP_QOS,
                                  raw=True)

        if role == "plant":
            state = publisher("floor_state")

            def on_control(k: int, state=state) -> None:  # noqa: ANN001
                if k == 0:
                    times[0] = time.monotonic()
                if k + 1 == steps:
                    times[1], done["plant"] = time.monotonic(), True
                else:
                    state(pack(k + 1))

            subscribe("floor_control", on_control)
            start[0] = lambda state=state: state(pack(0))
        elif role == "controller":
            control, have = publisher("floor_control"), {"state": set(), "estimates": set()}

            def arrived(kind: str, k: int, control=control, have=have) -> None:  # noqa: ANN001
                have[kind].add(k)
                if k in have["state"] and k in have["estimates"]:
                    have["state"].discard(k)
                    have["estimates"].discard(k)
                    control(pack(k))
                    done["controller"] = k + 1 == steps

            subscribe("floor_state", lambda k, a=arrived: a("state", k))
            subscribe("floor_estimates", lambda k, a=arrived: a("estimates", k))
        else:
            estimates = publisher("floor_estimates")

            def on_state(k: int, estimates=estimates) -> None:  # noqa: ANN001
                if k == 0:
                    estimates(pack(0))
                estimates(pack(k + 1))
                done["estimator"] = k + 1 == steps

            subscribe("floor_state", on_state)
    return nodes, done, times, start[0]


def node(roles: tuple[str, ...], steps: int) -> None:
    """The nodes of ``roles`` in this process; with the plant, print its steps/s from step 0 to the last."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor

    context = Context()
    rclpy.init(context=context)
    nodes, done, times, start = _roles(context, roles, steps)
    executor = EventsExecutor(context=context)
    for n in nodes:
        executor.add_node(n)
    if "plant" in roles:
        plant = nodes[roles.index("plant")]
        while plant.count_subscribers("floor_state") < 2 or plant.count_publishers("floor_control") < 1:
            executor.spin_once(timeout_sec=0.01)
        time.sleep(0.5)
        start()
    while not all(done.values()):
        executor.spin_once(timeout_sec=0.1)
    if "plant" in roles:
        print(f"{steps / (times[1] - times[0]):.0f}")
    time.sleep(0.3)  # let the last messages go out


def run(steps: int, mode: str) -> float:
    """The lockstep once (``two cores``, ``one core``: three processes; ``one process``); steps/s."""
    if mode == "one process":
        groups = [",".join(ROLES)]
    else:
        groups = list(ROLES)
    pin = ["taskset", "-c", "0"] if mode == "one core" else []
    procs = [subprocess.Popen([*pin, sys.executable, __file__, "--role", g, "--steps", str(steps)],
                              stdout=subprocess.PIPE, text=True) for g in groups]
    try:
        out = [p.communicate(timeout=120)[0] for p in procs]
    finally:  # a role left waiting for its peers would spin on, and a later run would hear it
        for p in procs:
            p.kill()
    return float(out[-1].strip())


def core_rate(steps: int) -> float:
    """The pure core loop's steps/s on config/abc.yaml, for the ratio."""
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from gyro_sim.loop.config import LoopConfig
    from gyro_sim.loop.simulate import simulate

    config = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "config", "abc.yaml")
    cfg = LoopConfig.from_files(config, overrides={"horizon": steps * 1e-3})
    simulate(LoopConfig.from_files(config, overrides={"horizon": 0.01}))  # load the compiled kernels first
    t0 = time.perf_counter()
    simulate(cfg)
    return steps / (time.perf_counter() - t0)


def graph_rate(steps: int, mode: str) -> float:
    """The real graph's steps/s (``bench/loop.py --mode``: ``events`` in one process, ``three`` processes)."""
    import json

    loop = os.path.join(os.path.dirname(os.path.abspath(__file__)), "loop.py")
    out = subprocess.run([sys.executable, loop, "--mode", mode, "--steps", str(steps)], capture_output=True,
                         text=True, check=True)
    rate: float = json.loads(out.stdout.strip().splitlines()[-1])["steps_per_s"]
    return rate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--role", help="internal: the roles of one process, comma-separated")
    args = parser.parse_args()
    if args.role:
        node(tuple(args.role.split(",")), args.steps)
        return 0
    rates: dict[str, list[float]] = {"two cores": [], "one core": [], "one process": [], "pure core loop": [],
                                     "graph, one process": [], "graph, three processes": []}
    for _ in range(args.repeat):
        for label in rates:
            if label == "pure core loop":
                rates[label].append(core_rate(args.steps))
            elif label.startswith("graph"):
                rates[label].append(graph_rate(args.steps, "events" if label.endswith("one process") else "three"))
            else:
                rates[label].append(run(args.steps, label))
    print(f"transport floor, trivial callbacks, {args.steps} steps, median of {args.repeat} interleaved rounds:")
    core = statistics.median(rates["pure core loop"])
    for label, r in rates.items():
        where = {"two cores": "3 processes, two cores", "one core": "3 processes, taskset -c 0",
                 "one process": "1 process, EventsExecutor", "pure core loop": "the real math, no ROS",
                 "graph, one process": "real graph, 1 process",
                 "graph, three processes": "real graph, 3 processes"}[label]
        floor = {"graph, one process": "one process", "graph, three processes": "two cores"}.get(label)
        of_floor = f"  {statistics.median(r) / statistics.median(rates[floor]):5.2f} of its floor" if floor else ""
        print(f"  {where:28s} {statistics.median(r):8,.0f} steps/s  (min-max {min(r):,.0f}-{max(r):,.0f})"
              f"  {statistics.median(r) / core:6.3f} of the core{of_floor}")
    Path(__file__).with_name("floor_results.json").write_text(json.dumps(
        {"median": {label: statistics.median(r) for label, r in rates.items()}, "runs": rates}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
