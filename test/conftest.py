"""Test isolation: a fresh ROS domain per test run, localhost-only discovery."""

from __future__ import annotations

import os
import random
import signal
import sys
from pathlib import Path

import pytest

# Before anything imports rclpy: DDS of this run sees no other run. A run takes a block of 25
# domains (its own id and 24 for fresh_domain), one of 9 blocks up to 225 (Fast DDS's default ports
# allow up to 232), in random order the first one no other run of this project holds (a flock on
# /tmp/gyro_loop-domains-<id>.lock, held until this process exits). A run of another project may
# still pick one of them; then a stranger's publisher on a loop topic stops the run with an error
# naming it (it cannot pass by luck).


def _claim_domain_block() -> int:
    import fcntl

    bases = [1 + 25 * i for i in range(9)]
    random.SystemRandom().shuffle(bases)
    for base in bases:
        lock = open(f"/tmp/gyro_loop-domains-{base}.lock", "a")  # noqa: SIM115 - held for the session
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _HELD.append(lock)
        return base
    return bases[0]  # all nine held: share one, and fail loudly if it shows


_HELD: list = []
os.environ["ROS_DOMAIN_ID"] = str(_claim_domain_block())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")
# `make` builds the package into the venv, which is then the ROS prefix.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


DDS_EXECUTABLES = ("plant_node", "controller_node", "estimator_node", "recorder_node", "player_node", "gyro_run",
                   "gyro_replay", "intruder.py", "rate_driver.py")
"""Programs that start DDS participants (the package's nodes and the tools that run them, the tests' helpers)."""


def pytest_configure(config):
    # A suite started in the background by a non-interactive shell inherits SIGINT ignored, and so would every
    # process it starts: the Ctrl-C tests would then test nothing (and fail). Python's own handler instead.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    config.addinivalue_line("markers", "ros: starts DDS participants (rclpy nodes in the test or node processes); "
                                       "`make test-fast` leaves these out")
    config.addinivalue_line("markers", "slow: takes more than 4 s alone without DDS (an end-to-end tool run, a Dask "
                                       "cluster, statistics over many seeds); `make test-fast` leaves these out")


@pytest.fixture(autouse=True)
def dds_only_where_marked(request, monkeypatch):
    """A test without the ``ros`` marker that starts DDS fails at once, naming itself: the marker stays true."""
    if request.node.get_closest_marker("ros") is not None:
        yield
        return
    import subprocess

    from rclpy.context import Context

    def refuse(what):
        raise AssertionError(f"{request.node.nodeid} starts DDS ({what}): mark it @pytest.mark.ros")

    real_popen = subprocess.Popen.__init__

    def popen(self, args, *rest, **kwargs):
        words = [args] if isinstance(args, (str, Path)) else list(args)
        if any(str(w).endswith(DDS_EXECUTABLES) or any(f"/{e} " in str(w) for e in DDS_EXECUTABLES) for w in words):
            refuse(" ".join(map(str, words))[:200])
        real_popen(self, args, *rest, **kwargs)

    monkeypatch.setattr(Context, "init", lambda *a, **k: refuse("an rclpy Context"))
    monkeypatch.setattr(subprocess.Popen, "__init__", popen)
    yield


TEST_LIMIT_S = 300.0
"""The longest a test may take (the slowest takes ~25 s alone) before the run ends with every thread's traceback."""


_REAL_STDERR: list = []


def _real_stderr(config):
    """The run's own stderr (pytest's capture saved it; a dump into the capture file would be lost)."""
    if not _REAL_STDERR:
        capture = config.pluginmanager.getplugin("capturemanager")
        fd = getattr(getattr(getattr(capture, "_global_capturing", None), "err", None), "targetfd_save", None)
        _REAL_STDERR.append(os.fdopen(os.dup(fd), "w") if isinstance(fd, int) else sys.__stderr__)
    return _REAL_STDERR[0]


@pytest.fixture(autouse=True)
def hang_guard(request):
    """A hung test ends the run after ``TEST_LIMIT_S`` with the tracebacks, not after CI's 90 minutes.

    faulthandler's timer is a C thread: it fires while a deadlocked Fast DDS teardown holds the GIL in
    ``rcl_node_fini`` (Fast-DDS#6513; seen once: the test process spun there for 12 minutes), where
    no Python timeout ever runs.
    """
    import faulthandler

    faulthandler.dump_traceback_later(TEST_LIMIT_S, exit=True, file=_real_stderr(request.config))
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="session", autouse=True)
def no_shared_memory_left_behind():
    """Remove the Fast DDS segments this run's killed processes left in /dev/shm (and only those)."""
    import time

    from helpers import stale_fastdds_segments

    shm = Path("/dev/shm")
    before = {p.name for p in shm.iterdir()} if shm.is_dir() else set()
    start = time.time()
    yield
    for path in stale_fastdds_segments(start, before):
        path.unlink(missing_ok=True)


@pytest.fixture
def abc_yaml() -> Path:
    """The main job's parameter file."""
    return CONFIG / "abc.yaml"


@pytest.fixture
def prefix() -> Path:
    """The install prefix of gyro_loop, as ament_index finds it."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("gyro_loop"))


@pytest.fixture
def mplcleanup():
    """Close every matplotlib figure a test opened (python-control's fixture)."""
    import matplotlib.pyplot as plt

    yield
    plt.close("all")


def write_params(path: Path, text: str) -> Path:
    """Write a parameter YAML file and return its path."""
    path.write_text(text)
    return path


@pytest.fixture
def harness():
    """``harness(*(NodeClass, {overrides}))``: nodes under test with a probe in a private context, closed after."""
    from helpers import Harness

    made = []

    def make(*nodes):
        made.append(Harness(*nodes))
        return made[-1]

    yield make
    for h in made:
        h.close()
