"""A true rate driven from the input topic by a separate process: recorded, replayed, deterministic."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gyro_sim.bag.reader import load_run, read_raw
from gyro_sim.graph import run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.cdr import decode_vector3_stamped

pytestmark = pytest.mark.ros  # every test here starts DDS participants

HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent / "config" / "abc.yaml"
RUN = {"horizon": 1.5, "rate.profile": "topic", "estimator.method": "least_squares",
       "correction.gamma": [100.0, 100.0, 100.0], "estimator.forgetting": 0.999}
PERIOD_NS, SAMPLES = 50_000, 31  # a sample every 50 periods (50 µs), t = 0 … 1.5 ms


def driven_run(bag: Path):
    driver = subprocess.Popen([sys.executable, str(HERE / "rate_driver.py"), str(PERIOD_NS), str(SAMPLES)],
                              stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        run = run_graph([CONFIG], overrides=RUN, bag=bag)
    finally:
        _, err = ended(driver)
    assert driver.returncode == 0, err
    return run


def ended(driver: subprocess.Popen) -> tuple[str, str]:
    """Let the driver go (its stdin closed), then its output once it exits (at most 60 s), killed if it has not.

    Called after the graph's participants are deleted: the driver never leaves while they are (Fast-DDS#6513,
    test/rate_driver.py). Once a driver stuck in its teardown spun at 83 % of a core for 40 minutes after its
    test had failed: a stuck one must not outlive the test.
    """
    try:
        return driver.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        driver.kill()
        return driver.communicate()


def test_a_driven_rate_is_recorded_replayable_and_repeatable(tmp_path):
    first = driven_run(tmp_path / "a")
    raw, _ = read_raw(tmp_path / "a", ["angular_rate_input"])
    published = [(j * PERIOD_NS, 10.0 + 5.0 * math.sin(j / 3)) for j in range(SAMPLES)]
    recorded = [(s, v[2]) for s, v in map(decode_vector3_stamped, raw["angular_rate_input"])]
    assert recorded == published  # the bag holds every sample the driver published, bit for bit
    run = load_run(tmp_path / "a")
    rates = run.cfg.true_rates()
    assert rates is not None
    np.testing.assert_array_equal(rates[::50] * 1000.0, [v for _, v in published[:30]])
    assert rates[49] == rates[0] and rates[50] != rates[49]  # held until the next sample's stamp
    core = simulate(run.cfg)  # the pure loop on the recorded input equals the graph bit for bit
    assert np.array_equal(core.state, run.trajectory.state) and np.array_equal(core.estimates,
                                                                              run.trajectory.estimates)
    second = driven_run(tmp_path / "b")
    assert np.array_equal(first.trajectory.state, second.trajectory.state)
    assert np.array_equal(first.trajectory.estimates, second.trajectory.estimates)


def test_an_optional_input_that_never_comes_leaves_the_constant_rate(tmp_path):
    """rate.input_required: false and no driver: the plant does not wait; Ω_z stays physical.omega_z.

    The run equals the constant-rate run bit for bit, and the bag says so (no input samples, Ω_z(t) = offset).
    """
    optional = run_graph([CONFIG], overrides=RUN | {"horizon": 0.5, "rate.input_required": False},
                         bag=tmp_path / "optional")
    constant = simulate(LoopConfig.from_files(CONFIG, overrides=RUN | {"horizon": 0.5, "rate.profile": "constant"}))
    assert np.array_equal(optional.trajectory.state, constant.state)
    assert np.array_equal(optional.trajectory.estimates, constant.estimates)
    raw, _ = read_raw(tmp_path / "optional", ["angular_rate_input"])
    assert raw.get("angular_rate_input", []) == []
    recorded = load_run(tmp_path / "optional")
    rates = recorded.cfg.true_rates()
    assert rates is not None and np.all(rates == recorded.cfg.plant.omega_z)


def test_the_bag_holds_the_rate_the_plant_applied_not_what_a_driver_sent(tmp_path):
    """A careless driver (test/rate_driver.py careless): NaN, inf, out of order, a repeated stamp, then late samples.

    The plant refuses the first three kinds, applies a late sample from the period it reaches the plant,
    and a sample superseded before its period never (which ones are late depends on when the plant
    starts: with ``rate.input_required: false`` it does not wait for the driver); the bag's own
    configuration must then reproduce the run bit for bit (before 'angular_rate_applied', the analysis
    rebuilt Ω_z(t) from every input sample at its stamp: NaN from period 2 on, and the late samples
    1,000s of periods too early).
    """
    driver = subprocess.Popen([sys.executable, str(HERE / "rate_driver.py"), "careless"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert driver.stdout is not None and driver.stdout.readline() == "ready\n"
        run_graph([CONFIG], overrides=RUN | {"horizon": 8.0, "rate.input_required": False}, bag=tmp_path / "bag")
    finally:
        _, err = ended(driver)
    assert driver.returncode == 0, err
    raw, _ = read_raw(tmp_path / "bag", ["angular_rate_input", "angular_rate_applied"])
    sent = [(s, v[2]) for s, v in map(decode_vector3_stamped, raw["angular_rate_input"])]
    applied = [(s, v[2]) for s, v in map(decode_vector3_stamped, raw["angular_rate_applied"])]
    assert sorted(map(str, sent[:6])) == sorted(map(str, [(0, 10.0), (2000, math.nan), (3000, math.inf), (5000, 12.0),
                                                          (4000, 99.0), (5000, 13.0)]))  # the bag keeps what was sent
    values = [v for _, v in applied]
    assert 99.0 not in values and all(map(math.isfinite, values))  # out of order, NaN, inf: refused
    stamp_of = {v: s for s, v in sent}
    assert all(s >= stamp_of[v] for s, v in applied)  # from its stamp on, or from when it came if later
    late = [(s, v) for s, v in applied if s > stamp_of[v]]
    assert len(late) >= 3, "the run ended before the driver's late samples reached the plant"
    assert [s for s, _ in applied] == sorted({s for s, _ in applied})
    run = load_run(tmp_path / "bag")
    core = simulate(run.cfg)
    assert np.array_equal(core.state, run.trajectory.state) and np.array_equal(core.estimates,
                                                                              run.trajectory.estimates)


def test_a_driver_far_ahead_of_the_run_is_told_what_it_lost(tmp_path, capfd):
    """40,000 samples published before the run through a publisher of depth 10,000: the plant says what it lost.

    The plant (test/rate_driver.py's publisher) gets the last 10,000 only (stamped from period 30,000 on);
    the first 30,000 were dropped by the publisher's history without a word, and the run went on at the
    offset. Now the plant says so, once.
    """
    driver = subprocess.Popen([sys.executable, str(HERE / "rate_driver.py"), "1000", "40000"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert driver.stdout is not None and driver.stdout.readline() == "published\n"  # all 40,000, then the run
        run = run_graph([CONFIG], overrides=RUN | {"horizon": 2.0}, bag=tmp_path / "bag")
    finally:  # the run (all of it before the driver's first kept sample) can end before the driver saw it
        driver.kill()
        ended(driver)
    said = capfd.readouterr().err
    warnings = [line for line in said.splitlines() if "the first sample on 'angular_rate_input'" in line]
    assert len(warnings) == 1 and "acts from period 30000 (stamp 30000000 ns); periods 0 to 29999 run at" in \
        warnings[0] and "they were lost" in warnings[0], said
    rates = run.cfg.true_rates()
    assert rates is not None and np.all(rates == run.cfg.plant.omega_z)  # the offset: what the bag says ran
