"""Benchmark: the transport's floor for the loop across three processes (not part of the test suite).

The same lockstep as plant_node, controller_node and estimator_node (state → controller and
estimator; estimates one step ahead → controller; control → plant), over the same QoS, with
callbacks that only read a step number and publish: what rclpy's EventsExecutor and Fast DDS
cost a step on this machine, whatever the nodes compute. Side by side: both cores, and all three
processes on CPU 0 (taskset), rounds interleaved, median of ``--repeat``.

    python bench/floor.py [--steps 10000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import struct
import subprocess
import sys
import time

ROLES = ("controller", "estimator", "plant")


def node(role: str, steps: int) -> None:
    """One process of the lockstep; the plant prints its steps/s from step 0 to the last."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from std_msgs.msg import Float64MultiArray

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from gyro_sim.ros.qos import LOOP_QOS

    rclpy.init()
    n = rclpy.create_node(f"floor_{role}")
    # 12 bytes, a CDR header and a step number: raw subscriptions never deserialise it
    pack, unpack = struct.Struct("<4xQ").pack, struct.Struct("<4xQ").unpack
    done, times = [False], [0.0, 0.0]

    def publisher(topic: str):  # noqa: ANN202 - bench code
        return n.create_publisher(Float64MultiArray, topic, LOOP_QOS).handle.publish_raw

    def subscribe(topic: str, callback) -> None:  # noqa: ANN001
        n.create_subscription(Float64MultiArray, topic, lambda raw: callback(unpack(raw[:12])[0]), LOOP_QOS,
                              raw=True)

    if role == "plant":
        state = publisher("floor_state")

        def on_control(k: int) -> None:
            if k == 0:
                times[0] = time.monotonic()
            if k + 1 == steps:
                times[1], done[0] = time.monotonic(), True
            else:
                state(pack(k + 1))

        subscribe("floor_control", on_control)
    elif role == "controller":
        control, have = publisher("floor_control"), {"state": set(), "estimates": set()}

        def arrived(kind: str, k: int) -> None:
            have[kind].add(k)
            if k in have["state"] and k in have["estimates"]:
                have["state"].discard(k)
                have["estimates"].discard(k)
                control(pack(k))
                done[0] = k + 1 == steps

        subscribe("floor_state", lambda k: arrived("state", k))
        subscribe("floor_estimates", lambda k: arrived("estimates", k))
    else:
        estimates = publisher("floor_estimates")

        def on_state(k: int) -> None:
            if k == 0:
                estimates(pack(0))
            estimates(pack(k + 1))
            done[0] = k + 1 == steps

        subscribe("floor_state", on_state)
    executor = EventsExecutor()
    executor.add_node(n)
    if role == "plant":
        while n.count_subscribers("floor_state") < 2 or n.count_publishers("floor_control") < 1:
            executor.spin_once(timeout_sec=0.01)
        time.sleep(0.5)
        state(pack(0))
    while not done[0]:
        executor.spin_once(timeout_sec=0.1)
    if role == "plant":
        print(f"{steps / (times[1] - times[0]):.0f}")
    time.sleep(0.3)  # let the last messages go out


def run(steps: int, one_core: bool) -> float:
    """The three processes once; steps/s."""
    pin = ["taskset", "-c", "0"] if one_core else []
    procs = [subprocess.Popen([*pin, sys.executable, __file__, "--role", r, "--steps", str(steps)],
                              stdout=subprocess.PIPE, text=True) for r in ROLES]
    out = [p.communicate(timeout=120)[0] for p in procs]
    return float(out[-1].strip())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--role", choices=ROLES, help="internal: one process of the lockstep")
    args = parser.parse_args()
    if args.role:
        node(args.role, args.steps)
        return 0
    rates: dict[str, list[float]] = {"two cores": [], "one core (taskset -c 0)": []}
    for _ in range(args.repeat):
        for label in rates:
            rates[label].append(run(args.steps, one_core="one" in label))
    print(f"transport floor, 3 processes, {args.steps} steps, median of {args.repeat}:")
    for label, r in rates.items():
        print(f"  {label:24s} {statistics.median(r):7,.0f} steps/s  (min-max {min(r):,.0f}-{max(r):,.0f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
