"""The conventional loop (law ftr + the demodulator): lock, rate, quadrature, and the graph equal to the loop."""

import itertools
import math

import numpy as np
import pytest
from conftest import CONFIG

from gyro_sim.core.parameters import ParameterError
from gyro_sim.graph import run_graph
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.simulate import simulate

FILES = (CONFIG / "abc.yaml", CONFIG / "ftr.yaml")


def config(**overrides: object) -> LoopConfig:
    return LoopConfig.from_files(*FILES, overrides=overrides)


def oscillation(x: np.ndarray, dt: float, omega: float) -> tuple[float, float]:
    """(frequency, amplitude) of the drive x over the samples, from its unwrapped phase atan2(x ω, ẋ)."""
    phase = np.unwrap(np.arctan2(x[:, 0] * omega, x[:, 2]))
    frequency = (phase[-1] - phase[0]) / ((len(x) - 1) * dt)
    return frequency, float(np.sqrt(x[-1, 0] ** 2 + (x[-1, 2] / frequency) ** 2))


CORNERS = list(itertools.product((-0.2, 0.2), repeat=3))


@pytest.mark.parametrize("spring,damping,coupling", CORNERS)
def test_the_pll_locks_to_the_true_resonance_and_the_agc_holds_the_amplitude(spring, damping, coupling):
    """From rest, the PLL starts at the nominal √K0_xx (9 % off the true one here) and finds the true plant's.

    Measured at 20 ms (the last 2 ms): |ω/√K_xx − 1| ≤ 5.2e-7, |A − 1 µm| ≤ 2e-7 µm, |y| ≤ 3.5e-6 µm
    for the eight corners of ±20 % (drive resonance 16.9 and 20.6 against 18.8 nominal).
    """
    cfg = config(horizon=20.0, **{"variation.spring": spring, "variation.damping": damping,
                                  "variation.coupling": coupling})
    run = simulate(cfg)
    resonance = math.sqrt(cfg.plant.stiffness[0, 0])
    assert abs(math.sqrt(cfg.nominal.stiffness[0, 0]) / resonance - 1.0) > 0.08  # the PLL was not given it
    frequency, amplitude = oscillation(run.state[-2000:], cfg.dt, resonance)
    assert frequency / resonance == pytest.approx(1.0, abs=1e-5)
    assert amplitude == pytest.approx(1.0, abs=1e-5)
    # quadrature nulled: the sense axis stays within 1e-5 q0 (its open-loop quadrature motion:
    # K_xy A/|K_yy − ω²| ≈ 0.4 q0)
    assert np.abs(run.state[-2000:, 1]).max() < 1e-5
    assert run.estimates[-1, 4] == pytest.approx(cfg.plant.stiffness[0, 1], rel=1e-2)  # its fit still settling: 1.4e-3


@pytest.mark.parametrize("rate", [10.0, -50.0])
def test_the_rate_is_read_from_the_rebalance_force_within_half_a_percent(rate):
    """Noise-free, d_xy at its nominal value: the reading after 100 ms is the true rate (measured: 1.3e-4 and 7e-5)."""
    cfg = config(horizon=100.0, **{"physical.omega_z": rate, "variation.coupling": 0.0})
    run = simulate(cfg)
    reading = run.estimates[-1, 6] * cfg.physical.omega0
    assert reading == pytest.approx(rate, rel=5e-3)
    assert run.rate_output is None or run.rate_output[-1, 1] > 0.0
    assert run.estimate_stddev[-1, 6] > 0.0


def test_the_damping_coupling_is_the_zero_rate_output_the_loop_cannot_see():
    """With d_xy 20 % off the nominal, FTR reads Ω_z + (d_xy − d0_xy)/(2m): 2 % of 10 rad/s here.

    The paper's adaptive scheme, driving both axes, identifies D_xy and Ω_z apart; this loop cannot.
    """
    cfg = config(horizon=100.0)
    run = simulate(cfg)
    zero_rate_output = (cfg.plant.damping[0, 1] - cfg.nominal.damping[0, 1]) / 2.0
    assert abs(zero_rate_output / cfg.plant.omega_z) > 0.015
    assert run.estimates[-1, 6] - cfg.plant.omega_z == pytest.approx(zero_rate_output, abs=5e-3 * 0.01)


def test_law_and_estimator_must_go_together():
    with pytest.raises(ParameterError, match="'law' = 'ftr' and 'estimator.method' = 'gradient'"):
        LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"law": "ftr"})
    with pytest.raises(ParameterError, match="'law' = 'abc' and 'estimator.method' = 'demodulator'"):
        LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"estimator.method": "demodulator"})
    with pytest.raises(ParameterError, match="'correction.gamma'"):
        config(**{"correction.gamma": [1.0, 1.0, 1.0]})


@pytest.mark.ros
def test_the_graph_equals_the_pure_loop_for_ftr():
    """Plant, controller (law ftr), estimator (demodulator) over DDS: bit for bit, thermal noise on."""
    overrides = {"horizon": 1.5, "noise.temperature": 300.0, "disturbance.noise_std": 0.01}
    core = simulate(config(**overrides))
    run = run_graph(list(FILES), overrides=overrides)
    assert set(run.exit_codes.values()) == {0}
    for a, b in ((core.state, run.trajectory.state), (core.control, run.trajectory.control),
                 (core.estimates, run.trajectory.estimates), (core.estimate_stddev, run.trajectory.estimate_stddev)):
        assert a is not None and b is not None and np.array_equal(a, b)
    assert (run.trajectory.estimate_stddev[-1, [4, 6]] > 0).all()


def test_ftr_reaches_its_thermal_limit_with_a_calibrated_one_sigma():
    """300 K, 4 seeds × 1 s of physical time, the rate output with a 1 ms memory, sampled at 10 kHz.

    The ARW fitted past 20 memories over the loop's own thermal limit (x driven alone at its resonance,
    0.0857 °/√h for abc.yaml's true plant: 2.6× below the two-axis drive's 0.221): the seeds'
    geometric mean within 0.9–1.1 (measured 1.01: 1.12, 1.02, 0.99, 0.92); the output's scatter over
    its stated 1σ within 0.85–1.15 for each seed (measured 0.93–1.03).
    """
    from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
    from gyro_sim.loop.bound import thermal_arw_limit
    from gyro_sim.loop.members import Members
    from gyro_sim.tools.figures_of_merit import WHITE_FROM_MEMORIES, allan

    memory = 1.0
    cfgs = [config(**{"horizon": 1000.0, "noise.temperature": 300.0, "estimator.output_time": memory,
                      "disturbance.seed": seed}) for seed in range(4)]
    chunks = []
    Members(cfgs).run(mean_every=100, on_chunk=lambda _, samples: chunks.append(samples.copy()), chunk=65536)
    samples = np.concatenate(chunks, axis=1) * cfgs[0].physical.omega0  # rad/s at 10 kHz
    limit = thermal_arw_limit(cfgs[0]) * DEG_PER_ROOT_HOUR
    assert limit == pytest.approx(0.0857, abs=0.0005)
    settled = samples[:, 200:]  # after 20 memories
    ratios = [allan(row, 1e4, white_from_s=WHITE_FROM_MEMORIES * 1e-3 * memory).arw_deg_sqrt_h / limit
              for row in settled[:, :, 0]]
    assert 0.9 < float(np.exp(np.mean(np.log(ratios)))) < 1.1, ratios
    calibration = settled[:, :, 0].std(axis=1) / settled[:, :, 1].mean(axis=1)
    assert ((0.85 < calibration) & (calibration < 1.15)).all(), calibration


@pytest.mark.slow
def test_the_analysis_reports_the_drive_start_up_and_draws_it(tmp_path, mplcleanup):
    """gyro_analyze of an ftr bag: the lock time (measured: 5.8 ms) with the final errors, and drive.png."""
    import json

    from gyro_sim.bag.simulated import write_bag
    from gyro_sim.tools.analyze import main

    cfg = config(horizon=30.0)
    write_bag(tmp_path / "bag", cfg, simulate(cfg))
    assert main([str(tmp_path / "bag"), "--out", str(tmp_path / "out")]) == 0
    drive = json.loads((tmp_path / "out" / "metrics.json").read_text())["drive"]
    assert 1.0 < drive["lock_time"] < 20.0, drive
    assert abs(drive["final_amplitude_error"]) < 1e-5 and abs(drive["final_frequency_error"]) < 1e-5
    assert abs(drive["final_phase_error_rad"]) < 1e-3
    data = (tmp_path / "out" / "drive.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
