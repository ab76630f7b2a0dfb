"""Helpers for the tests: processes started like `ros2 run`, fresh domains, parameter files, the harness."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from gyro_sim.core.parameters import RECORDER_WINDOW
from gyro_sim.ros.qos import LOOP_QOS
from gyro_sim.ros.runtime import close_all, make_executor
from gyro_sim.ros.topics import run_codecs

_used_domains: set[int] = set()


def fresh_domain() -> int:
    """A ROS domain id no other test of this run has used (the run's own id excluded).

    Tests that SIGKILL nodes, or that run two loops at once, take one: a killed
    participant stays listed, and its shared-memory port stays, for ~20 s.
    """
    base = int(os.environ["ROS_DOMAIN_ID"])
    block = range(base + 1, base + 25)  # the run's block (conftest); the oldest is reused when all are
    free = [d for d in block if d not in _used_domains]
    domain = free[0] if free else block[len(_used_domains) % len(block)]
    _used_domains.add(domain)
    return domain


def start_node(prefix: Path, executable: str, params: Sequence[Path], *extra: str,
               domain: int | None = None, ros_args: Sequence[str] = (),
               max_file_bytes: int | None = None) -> subprocess.Popen:
    """Start ``<prefix>/lib/gyro_loop/<executable> --ros-args --params-file … [ros_args]`` as `ros2 run` does.

    ``max_file_bytes`` caps the size of any file the process writes (RLIMIT_FSIZE): a write past it
    fails with EFBIG as a write to a full disk fails with ENOSPC (Python ignores SIGXFSZ).
    """
    cmd = [str(prefix / "lib" / "gyro_loop" / executable), *extra, "--ros-args"]
    for p in params:
        cmd += ["--params-file", str(p)]
    cmd += list(ros_args)
    env = dict(os.environ)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (max_file_bytes, max_file_bytes))

    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True, preexec_fn=limit if max_file_bytes else None)


def finish(procs: Sequence[subprocess.Popen], timeout: float = 30.0) -> list[tuple[int, str]]:
    """Wait for processes; return (exit code, stderr) of each, killing any still running."""
    out = []
    for p in procs:
        try:
            _, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        out.append((p.returncode, err))
    return out


def logged_at(err: str, text: str) -> float:
    """The wall time (s, ``time.time()``'s clock) of the first ROS log line in ``err`` that holds ``text``.

    A node's stop is timed by its line, not by its exit: a teardown can take up to the exit deadline
    (``TEARDOWN_LIMIT_S``, 5 s) when Fast DDS livelocks deleting a participant (eProsima/Fast-DDS#6513).
    """
    import re

    for line in err.splitlines():
        if text in line and (stamp := re.match(r"\[\w+\] \[(\d+\.\d+)\]", line)):
            return float(stamp.group(1))
    raise AssertionError(f"no log line with {text!r} in:\n{err}")


def write_yaml(path: Path, blocks: dict) -> Path:
    """Write {node or '/**': {dotted.param: value}} as a ROS 2 parameter file."""
    import yaml

    path.write_text(yaml.safe_dump({node: {"ros__parameters": params} for node, params in blocks.items()}))
    return path


def lyapunov_along(cfg, with_e1: bool = True):
    """V along a core-loop run: eq. (18) for ABC; without the ½ e1ᵀe1 term for Park (s = e2)."""
    import numpy as np

    from gyro_estimator.adaptive import lyapunov
    from gyro_sim.core.error_signals import tracking_errors
    from gyro_sim.core.model import from_vector
    from gyro_sim.loop.simulate import simulate

    traj = simulate(cfg)
    v = []
    for k in range(cfg.steps):
        x = traj.state[k]
        err = tracking_errors(x[:2], x[2:], cfg.reference.at(traj.time[k]), cfg.control_gains.c1)
        e1 = err.e1 if with_e1 else np.zeros(2)
        v.append(lyapunov(e1, err.e2, from_vector(traj.estimates[k]), cfg.plant, cfg.adaptation_gains))
    return np.array(v)


def stale_fastdds_segments(since: float, keep: set[str]) -> list[Path]:
    """Fast DDS segments made after ``since`` (not in ``keep``) whose owner is gone: provably this run's."""
    from gyro_sim.ros.shm import stale_segments

    return stale_segments(since=since, keep=keep, min_age=0.0)


def wait_until_recording(bag: Path, procs: Sequence[subprocess.Popen] = (), min_bytes: int = 100_000,
                         timeout: float = 30.0) -> None:
    """Wait until the recorder has put steps on disk (its storage file past ``min_bytes``).

    The file exists as soon as the recorder starts, long before the loop does on a loaded
    machine; the recorder flushes every 0.25 s, so the size says that steps are recorded.
    On a timeout the nodes ``procs`` are stopped and the error carries what each said.
    """
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        files = list(bag.glob("*.mcap")) + list(bag.glob("*.db3"))
        if files and files[0].stat().st_size >= min_bytes:
            return
        time.sleep(0.05)
    said = "".join(f"\n--- {' '.join(map(str, p.args))[-60:]} (exit {code}):\n{err[-2000:]}"
                   for p, (code, err) in zip(procs, finish(procs, timeout=1.0), strict=True))
    raise AssertionError(f"{bag}: nothing recorded after {timeout:g} s{said}")


HARNESS_RUN = "harness"
"""The run id of the nodes under a ``Harness``: the test plays their peers, with this id."""
STATE_CODEC, CONTROL_CODEC, ESTIMATES_CODEC = (run_codecs(HARNESS_RUN).state, run_codecs(HARNESS_RUN).control,
                                               run_codecs(HARNESS_RUN).estimates)

LOOP = ("state", "estimates", "control", "/clock")


NODES = ["recorder_node", "plant_node", "controller_node", "estimator_node"]


def start_loop(prefix: Path, params: list[Path], domain: int | None = None):
    """The four nodes as processes, like `ros2 run`, in a fresh domain (or ``domain``): (names, {name: proc})."""
    domain = fresh_domain() if domain is None else domain
    return NODES, {n: start_node(prefix, n, params, domain=domain) for n in NODES}


def start_probe(name: str, domain: int):
    """A node of the test's own, in a private context on ``domain``, with its executor."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(name, context=context)
    executor = make_executor("events", context)
    executor.add_node(node)
    return context, node, executor


def long_run(tmp_path: Path, abc: Path, **extra) -> list[Path]:
    bag = tmp_path / "bag"
    return [abc, write_yaml(tmp_path / "p.yaml", {
        # 3 s: a recorder that starts late on a loaded machine can lag its plant by > 1.5 s at the first
        # steps (seen once in a clean-clone CI run: "nothing recorded after 30 s", every node timed out).
        "/**": {"horizon": 1000.0, "lockstep.timeout": 3.0, **extra},
        "plant_node": {"lockstep.subscribers": 3, "lockstep.recorder_window": RECORDER_WINDOW},
        "recorder_node": {"recorder.path": str(bag)},
    })], bag


class Harness:
    """Nodes under test plus a probe node in one private context and executor."""

    def __init__(self, *nodes_and_overrides):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor("events", self.context)
        self.nodes = []
        for cls, overrides in nodes_and_overrides:
            overrides = {"lockstep.run_id": HARNESS_RUN, **overrides}
            node = cls(context=self.context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
            self.nodes.append(node)
            self.executor.add_node(node)
        self.probe = rclpy.create_node("probe", context=self.context)
        self.executor.add_node(self.probe)
        self.received: dict[str, list[bytes]] = {}

    def publisher(self, msg_class, topic):
        return self.probe.create_publisher(msg_class, topic, LOOP_QOS)

    def listen(self, msg_class, topic):
        self.received[topic] = []
        self.probe.create_subscription(msg_class, topic, self.received[topic].append, LOOP_QOS, raw=True)

    def spin(self, seconds: float, until=lambda: False):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        close_all(self.executor, self.nodes + [self.probe], self.context)
        self.executor = self.nodes = self.probe = None
