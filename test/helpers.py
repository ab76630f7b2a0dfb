"""Helpers for the tests: processes started like `ros2 run`, an in-process recorder."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Sequence

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from gyro_sim.base_node import close_all, make_executor, spin_until_finished
from gyro_sim.recorder_node import RecorderNode


def start_node(prefix: Path, executable: str, params: Sequence[Path], *extra: str) -> subprocess.Popen:
    """Start ``<prefix>/lib/gyro_loop/<executable> --ros-args --params-file …`` as `ros2 run` does."""
    cmd = [str(prefix / "lib" / "gyro_loop" / executable), *extra, "--ros-args"]
    for p in params:
        cmd += ["--params-file", str(p)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ), start_new_session=True)


def record(params: Sequence[Path], overrides: dict | None = None, timeout: float = 60.0) -> RecorderNode:
    """Run a recorder in this process, with a private Context, until the run is recorded."""
    context = Context()
    rclpy.init(context=context)
    node = executor = None
    try:
        cli = ["--ros-args"] + [a for p in params for a in ("--params-file", str(p))]
        node = RecorderNode(keep=True, context=context, cli_args=cli,
                            parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()])
        executor = make_executor("events", context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout

        def tick() -> None:
            if time.monotonic() > deadline:
                node.fail("test timeout")

        spin_until_finished(executor, [node], tick)
        return node
    finally:
        close_all(executor, [node] if node is not None else [], context)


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


def write_yaml(path: Path, blocks: dict) -> Path:
    """Write {node or '/**': {dotted.param: value}} as a ROS 2 parameter file."""
    import yaml

    path.write_text(yaml.safe_dump({node: {"ros__parameters": params} for node, params in blocks.items()}))
    return path
