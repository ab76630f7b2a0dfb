"""Peers that die, stop, never come or hang: every node ends in one line, the bag is kept."""


import os
import select
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    LOOP,
    NODES,
    finish,
    fresh_domain,
    logged_at,
    long_run,
    start_loop,
    start_node,
    start_probe,
    wait_until_recording,
    write_yaml,
)

from gyro_sim.bag.reader import load_run
from gyro_sim.core.parameters import RECORDER_WINDOW
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.runtime import close_all

pytestmark = pytest.mark.ros  # every test here starts DDS participants


@pytest.mark.parametrize("victim,topic", [("controller_node", "control"), ("estimator_node", "estimates")])
def test_killed_peer_stops_the_plant_naming_it_and_the_bag_is_kept(abc_yaml, prefix, tmp_path, victim, topic):
    params, bag = long_run(tmp_path, abc_yaml)
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()  # the killed node's participant lingers ~20 s: keep it away from other tests
    procs = dict(zip(names, (start_node(prefix, n, params, domain=domain) for n in names), strict=True))
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(1.0)
        procs[victim].kill()
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    code, err = results["plant_node"]
    assert code == 1, err
    assert "lockstep timeout" in err and f"/{victim}" in err and f"'{topic}'" in err, err
    assert "Traceback" not in err
    assert results["recorder_node"][0] == 1  # its own lockstep timeout, after closing the bag
    run = load_run(bag)
    assert not run.complete and min(run.counts[t] for t in LOOP) > 100
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": len(run.trajectory.time) * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_a_killed_recorder_loses_at_most_the_last_second(abc_yaml, prefix, tmp_path):
    """SIGKILL of the recorder mid-run: gyro_analyze recovers every flushed chunk into BAG.recovered.

    The plant cannot run more than
    lockstep.recorder_window (48) steps ahead of what the recorder has taken in, so its last step
    bounds what the recorder had; what is recovered is at most ~1 s (a few thousand steps) short of it.
    """
    import re

    params, bag = long_run(tmp_path, abc_yaml)
    names, procs = start_loop(prefix, params)
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(2.0)
        procs["recorder_node"].kill()
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    code, err = results["plant_node"]
    assert code == 1 and "recorder" in err, results
    reached = int(re.search(r"step (\d+)", err).group(1))
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "was not finished by its recorder: recovered" in out.stderr and "INCOMPLETE" in out.stdout
    run = load_run(bag.with_name("bag.recovered"))
    steps = len(run.trajectory.time)
    print(f"recovered {steps} steps; the plant had reached {reached}")
    assert reached - 2_500 < steps <= reached + 1, (steps, reached)
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": steps * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_a_full_disk_stops_the_recorder_in_one_line_and_its_peers_within_seconds(abc_yaml, prefix, tmp_path):
    """The recorder's files may not grow past 1.5 MB (RLIMIT_FSIZE: EFBIG, as ENOSPC on a full disk).

    Not less: the limit holds for the process's Fast DDS shared-memory segment too (549,408 bytes);
    at 400 kB the recorder fell back to UDP and twice in twelve runs took over 1.5 s to start.

    One line naming the bag and the free space, exit 1; the peers stop on the recorder's
    stop message (not on their 3 s lockstep timeout); gyro_analyze recovers the steps on disk,
    which equal the pure loop's.
    """
    params, bag = long_run(tmp_path, abc_yaml)
    domain = fresh_domain()
    procs = {n: start_node(prefix, n, params, domain=domain,
                           max_file_bytes=1_500_000 if n == "recorder_node" else None) for n in NODES}
    results = dict(zip(NODES, finish(list(procs.values()), timeout=60), strict=True))
    code, err = results["recorder_node"]
    errors = [line for line in err.splitlines() if "ERROR" in line]
    assert code == 1 and len(errors) == 1 and "Traceback" not in err, results
    assert f"cannot write the bag {bag}: File too large (" in errors[0], results
    assert "MiB free on its file system" in errors[0], errors
    for name in ("plant_node", "controller_node", "estimator_node"):
        code, err = results[name]
        assert code == 1 and "peer /recorder_node stopped (failed: cannot write the bag" in err, (name, err)
        assert "lockstep timeout" not in err, (name, err)
    out = subprocess.run([str(prefix / "lib" / "gyro_loop" / "gyro_analyze"), str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "recovered" in out.stderr, out.stderr
    run = load_run(bag.with_name("bag.recovered"))
    steps = len(run.trajectory.time)
    assert steps >= 100, steps  # 1.5 MB hold ~1,400 steps (~1.07 kB a step); a chunk is flushed every 0.25 s
    core = simulate(LoopConfig.from_files(*params, overrides={"horizon": steps * 1e-3}))
    assert np.array_equal(run.trajectory.state, core.state)


def test_peer_that_never_appears_gives_a_startup_timeout(abc_yaml, prefix, tmp_path):
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"lockstep.startup_timeout": 1.0}})]
    [(code, err)] = finish([start_node(prefix, "plant_node", params)])
    assert code == 1
    assert "startup timeout" in err and "no node publishes 'control' (the controller)" in err, err
    assert "subscribers of 'state': none (0 of 2)" in err, err


@pytest.mark.parametrize("node", ["plant_node", "controller_node", "estimator_node", "recorder_node"])
def test_use_sim_time_cannot_stop_the_watchdog(abc_yaml, prefix, tmp_path, node):
    """With use_sim_time and no /clock the watchdog still runs (on wall time): the node times out, not hangs."""
    params = [abc_yaml, write_yaml(tmp_path / "p.yaml", {"/**": {"lockstep.startup_timeout": 1.0}})]
    start = time.monotonic()
    [(code, err)] = finish([start_node(prefix, node, params, ros_args=("-p", "use_sim_time:=true"))], timeout=20)
    assert code == 1 and "startup timeout: no progress for 1 s" in err, err
    assert time.monotonic() - start < 15


@pytest.mark.parametrize("node", ["plant_node", "controller_node", "estimator_node"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_gives_a_clean_exit(abc_yaml, prefix, node, sig):
    proc = start_node(prefix, node, [abc_yaml])
    # its start-up line comes once its handlers are in (a fixed 1.5 s sleep lost the race on a loaded
    # machine: SIGTERM met the default action, exit -15)
    said, deadline = "", time.monotonic() + 60.0  # (a line on reclaimed shared memory may come first)
    while "steps of dt" not in said and time.monotonic() < deadline:
        if select.select([proc.stderr], [], [], 0.5)[0]:
            said += proc.stderr.readline()
    assert "steps of dt" in said, said
    time.sleep(0.5)  # spinning, waiting for its peers
    proc.send_signal(sig)
    [(code, err)] = finish([proc], timeout=10)
    assert code == 0, err
    assert "Traceback" not in err and "stopped by signal" in err


@pytest.mark.parametrize("victim", ["controller_node", "recorder_node"])
def test_a_node_stopped_cleanly_stops_its_peers_within_a_second(abc_yaml, prefix, tmp_path, victim):
    """A clean Ctrl-C of one node stops its peers at once, not after their lockstep.timeout.

    The stopped node says so on 'lockstep/stop'; its peers stop at once (exit 1: the run is not
    complete) and the recorder closes the bag, readable with every step it had. Each peer's stop is
    timed by its log line (~10 ms after the signal here): a process's exit can come up to the 5 s
    exit deadline later (a Fast DDS teardown livelock, once in a CI run: every process out after 5.1 s).
    """
    params, bag = long_run(tmp_path, abc_yaml, **{"lockstep.timeout": 10.0})
    names, procs = start_loop(prefix, params)
    try:
        wait_until_recording(bag, list(procs.values()))
        time.sleep(1.0)
        signalled = time.time()
        procs[victim].send_signal(signal.SIGINT)
        for p in procs.values():
            p.wait(timeout=8)  # the 5 s exit deadline at most; far below the 10 s lockstep.timeout
    finally:
        results = dict(zip(names, finish(list(procs.values())), strict=True))
    assert results[victim][0] == 0 and "stopped by signal" in results[victim][1]
    for name in set(names) - {victim}:
        code, err = results[name]
        assert code == 1 and f"peer /{victim} stopped (stopped by signal)" in err, (name, err)
        lag = logged_at(err, f"peer /{victim} stopped") - signalled
        assert lag < 1.0, (name, lag, err)
    run = load_run(bag)
    assert not run.complete and len(run.trajectory.time) > 100


def test_every_node_reports_on_diagnostics_and_a_stalled_plant_goes_stale(abc_yaml, prefix, tmp_path):
    """Every node reports on /diagnostics; a stalled plant turns STALE.

    ~1 Hz wall from each node: OK with its step and rate while running; after a SIGKILL of the
    controller the plant's status turns STALE (no step for > 2 s) before its timeout.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    params, _ = long_run(tmp_path, abc_yaml, **{"lockstep.timeout": 8.0})
    names = ["recorder_node", "plant_node", "controller_node", "estimator_node"]
    domain = fresh_domain()
    context, probe, executor = start_probe("diagnostics_probe", domain)
    seen: dict[str, list] = {}
    probe.create_subscription(DiagnosticArray, "/diagnostics",
                              lambda m: [seen.setdefault(s.name, []).append(s) for s in m.status], 100)
    procs = dict(zip(names, (start_node(prefix, n, params, domain=domain) for n in names), strict=True))
    try:
        def step_of(status) -> int:
            return int(next((kv.value for kv in status.values if kv.key == "step"), "0"))

        end = time.monotonic() + 30  # the loop runs (every node past step 0), each node has reported 3 times
        while (len(seen) < 4 or min(len(v) for v in seen.values()) < 3
               or min(step_of(v[-1]) for v in seen.values()) == 0):
            assert time.monotonic() < end, {k: v[-1] for k, v in seen.items()}
            executor.spin_once(timeout_sec=0.1)
        running = {name: statuses[-1] for name, statuses in seen.items()}
        procs["controller_node"].kill()
        end = time.monotonic() + 6
        stale = None
        while stale is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
            stale = next((s for s in seen["gyro_loop: plant_node"] if s.level == DiagnosticStatus.STALE), None)
    finally:
        for p in procs.values():
            p.kill()
        finish(list(procs.values()))
        close_all(executor, [probe], context)
    assert set(running) == {f"gyro_loop: {n}" for n in names}
    for status in running.values():
        values = {kv.key: kv.value for kv in status.values}
        # The one WARN a healthy run may show: the plant's recorder more than 32 of its 48 steps behind
        # (seen in 1 of 10 suite runs on a loaded machine); any other WARN or level fails.
        lagging = status.name == "gyro_loop: plant_node" and status.message.startswith("the recorder lags")
        assert (status.level == DiagnosticStatus.OK and status.message == "running") or (
            status.level == DiagnosticStatus.WARN and lagging), status
        assert int(values["step"]) > 0 and float(values["steps_per_s"]) > 100, values
    plant = {kv.key: kv.value for kv in running["gyro_loop: plant_node"].values}
    assert 0 <= int(plant["recorder_backlog"]) <= RECORDER_WINDOW
    estimator = {kv.key: kv.value for kv in running["gyro_loop: estimator_node"].values}
    assert estimator["omega_stddev_rad_s"] == "n/a" and "omega_estimate_rad_s" in estimator
    assert stale is not None and stale.message.startswith("no step for")


def test_a_killed_nodes_shared_memory_is_reclaimed_by_the_next_node_and_a_live_ones_is_not(abc_yaml, prefix):
    """A SIGKILLed node's Fast DDS segment stays in /dev/shm; the next node to start removes it.

    Fast DDS 2.14 does not reclaim it itself. Each node's own segment lock is the ``fastrtps_*_el`` file it
    holds open (/proc/PID/fd), so the test knows which is whose even with another test run on the machine.
    The victim's lock file is aged past ``shm.MIN_AGE`` (a lock is judged only once older, so a starting
    participant is never taken for a dead one).
    """
    from helpers import stale_fastdds_segments

    from gyro_sim.ros.shm import MIN_AGE

    def held_by(pid: int) -> set[str]:
        names = set()
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("/dev/shm/fastrtps_") and target.endswith("_el") and "_port" not in target:
                names.add(Path(target).name)
        return names

    shm = Path("/dev/shm")
    before = {p.name for p in shm.iterdir()}
    since = time.time()
    domain = fresh_domain()
    live, victim = (start_node(prefix, "recorder_node", [abc_yaml], domain=domain) for _ in range(2))
    procs = [live, victim]
    try:
        deadline = time.monotonic() + 10
        while not (held_by(live.pid) and held_by(victim.pid)) and time.monotonic() < deadline:
            time.sleep(0.1)
        live_segments, victim_segments = held_by(live.pid), held_by(victim.pid)
        assert live_segments and victim_segments
        stale = {p.name for p in stale_fastdds_segments(since, before)}
        assert not stale & (live_segments | victim_segments)  # both alive: neither is stale
        victim.kill()
        victim.wait(timeout=10)
        victim_files = [shm / n for name in victim_segments for n in (name, name.removesuffix("_el"))]
        assert all(p.exists() for p in victim_files)  # what Fast DDS leaves behind
        aged = time.time() - 2 * MIN_AGE
        for p in victim_files:
            os.utime(p, (aged, aged))
        procs.append(start_node(prefix, "recorder_node", [abc_yaml], domain=domain))
        deadline = time.monotonic() + 30
        while any(p.exists() for p in victim_files) and time.monotonic() < deadline:
            time.sleep(0.1)
        # Gone: removed by the node just started (it logs the MiB), or by another that started meanwhile (a
        # second test run on the machine shares /dev/shm); before, no node removed them.
        assert not any(p.exists() for p in victim_files)
        assert all((shm / name).exists() for name in live_segments)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        finish(procs)
