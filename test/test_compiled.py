"""The compiled core: the numbers of the numpy core it replaced, chunk-independent, and gyro_simulate."""

from __future__ import annotations

import hashlib
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIG

from gyro_sim.bag.reader import read_raw
from gyro_sim.core.compiled import SMALL_ANGLE, cos_sin, tan_ratio
from gyro_sim.core.parameters import as_float
from gyro_sim.graph import run_graph
from gyro_sim.loop.batch import summarize_members
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.loop.metrics import format_summary, summarize
from gyro_sim.loop.simulate import simulate
from gyro_sim.ros.cdr import ImuCodec, frame_id, stamp_ns
from gyro_sim.ros.topics import CLOCK, CONTROL, ESTIMATES, IMU, STATE, run_codecs
from gyro_sim.tools import simulate as simulate_tool

ABC = CONFIG / "abc.yaml"
SCENARIOS = CONFIG / "scenarios"
NUMPY_CORE = CONFIG.parent / "test" / "data" / "numpy_core_c3296bb.npz"
"""Every 50th step (and the last) of three runs of the numpy core (commit c3296bb), made on this project's
machines (AMD EPYC, OpenBLAS Haswell kernels), by the configurations of ``RUNS``."""
RUNS = {
    "ls_noise": ((ABC, SCENARIOS / "ls_noise.yaml"), {"horizon": 6.0, "estimator.prior_time": 0.5}),
    "ls_step": ((ABC, SCENARIOS / "ls_step_robust.yaml"),
                {"horizon": 6.0, "estimator.prior_time": 0.5, "disturbance.step_time": 3.0,
                 "disturbance.noise_std": 1.0}),
    "gradient_sine": ((ABC,), {"horizon": 6.0, "disturbance.noise_std": 1.0, "rate.profile": "sine",
                               "rate.amplitude": 5.0, "rate.frequency": 10.0, "substeps": 2, "robust.rho": 0.3,
                               "robust.boundary_layer": 0.05, "law": "park"}),
}


def test_the_paper_loop_keeps_the_numpy_cores_digest():
    """bench/digest.py's run: sha256 of state, estimates and control, as the numpy core computed it."""
    cfg = LoopConfig.from_files(ABC, overrides={"horizon": 10.0, "disturbance.noise_std": 1.0})
    traj = simulate(cfg)
    h = hashlib.sha256()
    for array in (traj.state, np.ascontiguousarray(traj.estimates[:, :7]), traj.control):
        h.update(array.tobytes())
    assert h.hexdigest().startswith("3fc31b4f186a4bca"), h.hexdigest()


@pytest.mark.parametrize("name", list(RUNS))
def test_the_compiled_core_reproduces_the_numpy_core(name):
    """Gradient law: bit for bit (the products pin OpenBLAS's formulas).

    Least squares: a Cholesky inverse instead of LAPACK's LU, so its estimates agree to <= 1e-6 of each
    column's range and the trajectory, which they feed back into, to 1e-9.
    """
    files, overrides = RUNS[name]
    traj = simulate(LoopConfig.from_files(*files, overrides=overrides))
    ref = np.load(NUMPY_CORE)
    idx = ref[f"{name}_index"]
    exact = name.startswith("gradient")
    for part, got, tol in (("state", traj.state, 1e-9), ("control", traj.control, 1e-9),
                           ("estimates", traj.estimates, 1e-6), ("stddev", traj.estimate_stddev, 1e-6)):
        want = ref[f"{name}_{part}"]
        if exact:
            assert np.array_equal(got[idx], want), part
        else:
            scale = np.maximum(np.abs(want).max(axis=0), 1e-300)
            assert (np.abs(got[idx] - want) / scale).max() <= tol, part


def _exact_cos_sin(a: float) -> tuple[Fraction, Fraction]:
    """The cosine and sine of the double a, by 14 terms of their series in rationals (|a| ≤ 0.05: exact to < 1e-40)."""
    x, c, s, term_c, term_s = Fraction(a), Fraction(0), Fraction(0), Fraction(1), Fraction(a)
    for n in range(14):
        c, s = c + term_c, s + term_s
        term_c = -term_c * x * x / ((2 * n + 1) * (2 * n + 2))
        term_s = -term_s * x * x / ((2 * n + 2) * (2 * n + 3))
    return c, s


def test_the_small_angle_series_are_within_an_ulp():
    """cos_sin and tan_ratio (FTR's half-period angle ω̂h/2 ≈ 5e-4): their series below SMALL_ANGLE, libm above."""
    rng = np.random.default_rng(7)
    angles = [*rng.uniform(-SMALL_ANGLE, SMALL_ANGLE, 300), *rng.uniform(-1e-4, 1e-4, 100), 5e-4, 1e-300,
              math.nextafter(SMALL_ANGLE, 0.0), -math.nextafter(SMALL_ANGLE, 0.0), SMALL_ANGLE, -0.05, 0.05]
    worst = 0.0
    for a in map(float, angles):
        exact_c, exact_s = _exact_cos_sin(a)
        c, s = cos_sin(a)
        for got, exact in ((c, exact_c), (s, exact_s), (tan_ratio(a), exact_s / exact_c / Fraction(a))):
            worst = max(worst, abs(float((Fraction(got) - exact) / Fraction(math.ulp(float(exact))))))
    assert worst <= 1.0, f"{worst:.2f} ulp"
    assert cos_sin(0.0) == (1.0, 0.0) and tan_ratio(0.0) == 1.0


@pytest.mark.parametrize("files,extra", [((ABC,), {}), ((ABC, SCENARIOS / "ls_step_robust.yaml"),
                                                       {"disturbance.step_time": 1.0, "estimator.prior_time": 0.3}),
                                         ((ABC,), {"rate.profile": "chirp", "rate.amplitude": 3.0,
                                                   "rate.sweep": [10.0, 300.0], "law": "dull"})],
                         ids=["gradient", "least_squares", "chirp-dull"])
def test_a_run_does_not_depend_on_its_chunks_or_the_prefetch(files, extra):
    cfg = LoopConfig.from_files(*files, overrides={"horizon": 2.0, "disturbance.noise_std": 1.0} | extra)
    runs = []
    for chunk, prefetch in ((4096, False), (7, False), (333, True)):
        m = Members([cfg])
        m.run(record=True, chunk=chunk, prefetch=prefetch)
        runs.append(m.trajectories()[0])
    for other in runs[1:]:
        for part in ("state", "control", "estimates", "estimate_stddev", "final_state"):
            a, b = getattr(runs[0], part), getattr(other, part)
            assert (a is None and b is None) or np.array_equal(a, b), part


@pytest.mark.parametrize("files", [(ABC, SCENARIOS / "ls_noise.yaml"), (ABC, CONFIG / "gyros" / "good_front_end.yaml"),
                                   (ABC, CONFIG / "ftr.yaml")], ids=["least_squares", "kalman", "demodulator"])
def test_a_recording_without_its_uncertainty_keeps_the_same_run_and_its_last_1_sigma(files):
    """gyro_simulate without --bag keeps x, u and θ only (``uncertainty=False``): the same bits, the summary's 1σ."""
    cfg = LoopConfig.from_files(*files, overrides={"horizon": 0.7, "estimator.prior_time": 0.2})
    runs = []
    for uncertainty, chunk in ((True, 4096), (False, 333)):  # the last step's 1σ across a chunk boundary
        m = Members([cfg])
        m.run(record=True, chunk=chunk, output_every=0, uncertainty=uncertainty)
        runs.append(m.trajectories()[0])
    full, lean = runs
    assert lean.estimate_stddev is None and lean.rate_output is None and full.final_stddev is None
    for part in ("state", "control", "estimates", "final_state"):
        assert np.array_equal(getattr(full, part), getattr(lean, part)), part
    assert np.array_equal(full.estimate_stddev[-1], lean.final_stddev)
    assert (full.estimate_stddev[-1] != full.estimate_stddev[-2]).any()  # the last step's, not the one before
    assert repr(summarize(full, cfg)) == repr(summarize(lean, cfg))  # NaN fields: == would differ
    assert format_summary(summarize(full, cfg)) == format_summary(summarize(lean, cfg))


def test_running_metrics_of_a_long_run_equal_the_recorded_runs(monkeypatch, capsys):
    """Past RECORD_LIMIT steps gyro_simulate keeps nothing: its table comes from the running sums."""
    cfg = LoopConfig.from_files(ABC, overrides={"horizon": 3.0})  # as the command line below runs it
    m = Members([cfg])
    m.run(chunk=1000)
    running = summarize_members(m)
    whole = summarize(simulate(cfg), cfg)
    assert running["rms_e1_x"][0] == pytest.approx(whole.rms_e1[0], rel=1e-12)
    assert running["max_e1_y"][0] == whole.max_e1[1]
    assert running["omega_estimate_rad_s"][0] == pytest.approx(whole.estimates.omega_z.estimate_rad_s, rel=1e-15)
    monkeypatch.setattr(simulate_tool, "RECORD_LIMIT", 1000)
    assert simulate_tool.main([str(ABC), "--horizon", "3.0", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "3000 steps in" in out and "steps/s" in out
    line = next(line for line in out.splitlines() if line.startswith("rms_e1_x "))
    assert float(line.split()[1]) == pytest.approx(whole.rms_e1[0], rel=1e-5)  # printed to 6 digits


def test_rate_out_holds_the_interval_means_of_the_estimate(tmp_path, capsys):
    """--rate-interval 0.5 ms = 500 periods of 1 µs: rows t_s, the rate output, the variance 'imu' states.

    t_s is the time of the interval's last state. For the gradient law the output is the interval's mean of Ω̂_z
    after each x_k [rad/s], its variance imu.rate_variance.
    """
    out = tmp_path / "rate.csv"
    assert simulate_tool.main([str(ABC), "--horizon", "2.2", "--rate-out", str(out), "--rate-interval", "5e-4",
                               "--quiet"]) == 0
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "t_s,omega_hat_rad_s,variance_rad2_s2"
    cfg = LoopConfig.from_files(ABC, overrides={"horizon": 2.2})
    omega = simulate(cfg).rate_output[:, 0] * cfg.physical.omega0  # the gradient law's Ω̂_z after x_k
    want = omega[:2000].reshape(4, 500).mean(axis=1)  # the last 200 steps make no whole interval
    assert rows.shape == (4, 3)
    np.testing.assert_allclose(rows[:, 0], [4.99e-4, 9.99e-4, 1.499e-3, 1.999e-3], rtol=1e-12)
    np.testing.assert_allclose(rows[:, 1], want, rtol=1e-12)
    assert list(rows[:, 2]) == [as_float(cfg.values["imu.rate_variance"])] * 4
    assert simulate_tool.main([str(ABC), "--rate-out", str(out), "--rate-interval", "3.3e-7"]) == 2
    assert "not a whole number of control periods" in capsys.readouterr().err


def test_imu_of_least_squares_is_its_output_sampled_at_each_intervals_end(tmp_path):
    """What docs/parameters.md says of ``imu.rate`` (issue 34): for least squares a sample, not a mean.

    The bag's 'imu' holds the rate output after the interval's last state, exactly (the gradient law's is the
    interval's mean: test_rate_out_holds_the_interval_means_of_the_estimate, test_imu).
    """
    from gyro_sim.bag.connections import TYPESTORE
    from gyro_sim.loop.schema import SCHEMA

    yaml = tmp_path / "ls.yaml"
    yaml.write_text("/**:\n  ros__parameters:\n    estimator:\n      method: least_squares\n"
                    "      prior_time: 0.2\n      output_time: 0.1\n    imu:\n      rate: 125000.0\n")
    bag = tmp_path / "bag"
    assert simulate_tool.main([str(ABC), str(SCENARIOS / "ls_noise.yaml"), str(yaml), "--horizon", "0.8", "--bag",
                               str(bag), "--quiet"]) == 0
    raw, _ = read_raw(bag, [IMU])
    cfg = LoopConfig.from_files(ABC, SCENARIOS / "ls_noise.yaml", yaml, overrides={"horizon": 0.8})
    every = cfg.imu_periods
    output = simulate(cfg).rate_output[:, 0] * cfg.physical.omega0
    sampled = output[every - 1 :: every]
    got = [TYPESTORE.deserialize_cdr(m, "sensor_msgs/msg/Imu").angular_velocity.z for m in raw[IMU]]
    assert every == 8 and len(got) == len(sampled) == 100 and np.array_equal(got, sampled)
    assert not np.array_equal(sampled, output[: 100 * every].reshape(100, every).mean(axis=1))
    text = SCHEMA.specs["imu.rate"].description
    assert "gradient law's Omega^_z averaged over the interval" in text
    assert "squares', the demodulator's and the Kalman filter's rate output sampled at the interval's end" in text


@pytest.mark.ros
def test_gyro_simulate_writes_the_bag_the_graph_records(tmp_path):
    """Same topics, same messages (the run id in the frame id aside), least squares with imu messages."""
    files = [ABC, SCENARIOS / "ls_noise.yaml"]
    overrides = {"horizon": 0.8, "estimator.prior_time": 0.2, "estimator.output_time": 0.1, "imu.rate": 125000.0}
    graph_bag, sim_bag = tmp_path / "graph", tmp_path / "sim"
    run = run_graph(files, overrides=overrides, bag=graph_bag)
    assert set(run.exit_codes.values()) == {0}
    args = [str(f) for f in files] + ["--horizon", "0.8", "--bag", str(sim_bag), "--quiet"]
    yaml = tmp_path / "extra.yaml"
    yaml.write_text("/**:\n  ros__parameters:\n    estimator:\n      prior_time: 0.2\n      output_time: 0.1\n"
                    "    imu:\n      rate: 125000.0\n")
    assert simulate_tool.main([*args[:2], str(yaml), *args[2:]]) == 0
    graph, _ = read_raw(graph_bag)
    sim, _ = read_raw(sim_bag)
    loop = (STATE, ESTIMATES, CONTROL, CLOCK, IMU)
    assert {t for t in loop if graph.get(t)} == {t for t in loop if sim.get(t)} == set(loop)
    frames = {}
    for name, raw in (("graph", graph), ("sim", sim)):
        run_id = frame_id(raw[STATE][0])
        assert run_id and all(frame_id(r) == run_id for t in (STATE, ESTIMATES, CONTROL) for r in raw[t])
        codecs = run_codecs(run_id)
        frames[name] = (
            np.array([codecs.state.decode(r) for r in raw[STATE]], dtype=object),
            np.array([codecs.estimates.decode(r) for r in raw[ESTIMATES]], dtype=object),
            np.array([codecs.control.decode(r) for r in raw[CONTROL]], dtype=object),
            [stamp_ns(r) for r in raw[CLOCK]],
            np.array([ImuCodec("imu_link").decode(r) for r in raw[IMU]], dtype=object),
        )
    for a, b in zip(frames["graph"], frames["sim"], strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert len(sim[IMU]) == 100  # the means over steps 0–7, 8–15, …, 792–799, stamped t_7, t_15, …


def test_an_edit_to_any_file_of_the_math_recompiles_the_core(tmp_path, monkeypatch):
    """The cache directory is named by a digest of every file of the math layers: an edit of a law moves it.

    numba checks only the file that defines a function, and the small kernels are inlined into their callers.
    """
    import shutil

    from gyro_sim.core import compiled
    from gyro_sim.core.compiled import CACHE_DIR, MATH_DIRS, cache_dir

    root = Path(compiled.__file__).resolve().parents[2]  # the tree, or the installed copy `make test` tests
    assert CACHE_DIR == cache_dir(root)
    for d in MATH_DIRS:
        shutil.copytree(root / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    before = cache_dir(tmp_path)
    assert before.parent == tmp_path / "gyro_loop-numba" and before.name == CACHE_DIR.name
    law = tmp_path / "gyro_controller" / "laws.py"
    law.write_text(law.read_text().replace("ux, uy = ux - err[0], uy - err[1]", "ux, uy = ux - err[0], uy"))
    assert cache_dir(tmp_path) != before
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert cache_dir(tmp_path).parent == tmp_path / "elsewhere" / "gyro_loop-numba"
