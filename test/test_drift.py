"""The temperature drift: a Gauss–Markov ΔT that moves the springs and couplings, in the nodes and the loop alike."""

import numpy as np
import pytest

from gyro_sim.core.drift import DRIFT_PERIODS, DriftSpec, DriftStream, drifted_matrices
from gyro_sim.core.plant import Propagator, rk4
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.loop.simulate import simulate


def config(**values):
    return LoopConfig.from_values(SCHEMA.resolve(list(values.items())))


def samples(spec, periods, block):
    """ΔT at each sample (every DRIFT_PERIODS periods), drawn in blocks of ``block`` periods."""
    stream, out, start = DriftStream(spec), [], 0
    while start < periods:
        stop = min(start + block, periods)
        rows = np.empty(stop - start)
        stream.block_into(start, stop, rows)
        first = -start % DRIFT_PERIODS
        out.append(rows[first::DRIFT_PERIODS])
        start = stop
    return np.concatenate(out)


def test_the_temperature_is_a_stationary_gauss_markov_process_whatever_the_blocks():
    """ΔT's σ and correlation are the process's, its bits independent of the blocks.

    σ = 0.5 K, τ = 10 ms, one sample a ms (a = e^−0.1): 40,000 samples give σ within 5 % (±2.2 % at
    ~2,000 independent ones) and the lag-1 correlation within 0.01 of a; blocks of 4,096 or 65,536
    periods give the same bits, the value held over each sample's 1,000 periods.
    """
    spec = DriftSpec(0.5, 0.01, (0.0, 0.0, 0.0), 1e-3, seed=4)
    a = samples(spec, 40_000 * DRIFT_PERIODS, 65_536)
    assert np.array_equal(a, samples(spec, 40_000 * DRIFT_PERIODS, 4096))
    assert a.std() == pytest.approx(0.5, rel=0.05)
    assert np.corrcoef(a[:-1], a[1:])[0, 1] == pytest.approx(np.exp(-0.1), abs=0.01)
    rows = np.empty(3 * DRIFT_PERIODS)
    DriftStream(spec).block_into(0, len(rows), rows)
    assert len(set(rows[:DRIFT_PERIODS])) == 1 and rows[DRIFT_PERIODS] != rows[0]


def test_the_plant_integrates_the_drifted_springs_and_couplings():
    """At ΔT the propagator's Φ is RK4 of k_xx, k_yy × (1 + c_k ΔT), k_xy × (1 + c_q ΔT), d_xy × (1 + c_d ΔT)."""
    cfg = config(**{"drift.temperature_std": 2.0, "drift.coefficients": [-6e-5, 1e-3, 2e-3]})
    assert cfg.drift is not None and cfg.drift.sample_time == pytest.approx(1e-3)
    table = cfg.drift_table()
    offset = table.at_step(0)
    prop = Propagator(cfg.plant, cfg.dt, cfg.substeps, drift=cfg.drift_table(), drift_coefficients=cfg.drift.array)
    prop.step(np.zeros(4), np.zeros(2), 0)
    d, k = drifted_matrices(cfg.plant.damping, cfg.plant.stiffness, cfg.drift.array, offset)
    assert k[0, 0] == pytest.approx(cfg.plant.stiffness[0, 0] * (1 - 6e-5 * offset), rel=1e-15)
    assert d[0, 1] == pytest.approx(cfg.plant.damping[0, 1] * (1 + 2e-3 * offset), rel=1e-15)
    assert d[0, 0] == cfg.plant.damping[0, 0] and k[0, 1] == k[1, 0] and d[0, 1] == d[1, 0]
    phi, _ = rk4(d, k, float(cfg.plant.omega_z), cfg.dt, cfg.substeps)
    assert np.array_equal(prop.phi, phi) and offset != 0.0


def test_the_drift_moves_the_rate_output():
    """A fast, large drift spreads least squares' rate output far beyond the thermal noise.

    At 300 K, σ = 1 K and τ = 20 ms spread the output after 50 ms ≥ 20× as much as the thermal noise
    alone (measured 0.145 against 5.4e-4 rad/s): the frequency's temperature coefficient moves K
    faster than the 10 ms memory follows.
    """
    base = {"horizon": 200.0, "estimator.method": "least_squares", "correction.gamma": [100.0] * 3,
            "noise.temperature": 300.0}
    spreads = []
    for drift in ({}, {"drift.temperature_std": 1.0, "drift.time_constant": 0.02}):
        run = simulate(config(**base, **drift))
        spreads.append(float(np.std(run.rate_output[50_000:, 0])) * 1000.0)
    assert spreads[1] > 20 * spreads[0], spreads


def test_a_die_with_a_thermal_time_is_smooth_and_keeps_its_std():
    """τ_th = 50 ms on τ = 10 ms, σ = 0.5 K: the die's ΔT keeps σ, its steps are small and correlated.

    40,000 samples (one a ms): σ within 5 % (~±3 % at its ~1,000 independent values); the steps'
    std ≤ 1/10 of the Gauss–Markov process's own (measured 0.022 against 0.22 K) and consecutive steps
    correlated > 0.9 (the Gauss–Markov's: ≈ −0.05): the white jumps are gone. Blocks of 4,096 and
    65,536 periods give the same bits.
    """
    smooth = DriftSpec(0.5, 0.01, (0.0, 0.0, 0.0), 1e-3, seed=4, thermal_time=0.05)
    a = samples(smooth, 40_000 * DRIFT_PERIODS, 65_536)
    assert np.array_equal(a, samples(smooth, 40_000 * DRIFT_PERIODS, 4096))
    assert a.std() == pytest.approx(0.5, rel=0.05)
    rough = samples(DriftSpec(0.5, 0.01, (0.0, 0.0, 0.0), 1e-3, seed=4), 40_000 * DRIFT_PERIODS, 65_536)
    steps, rough_steps = np.diff(a), np.diff(rough)
    assert steps.std() < 0.1 * rough_steps.std(), (steps.std(), rough_steps.std())
    assert np.corrcoef(steps[:-1], steps[1:])[0, 1] > 0.9
    assert abs(np.corrcoef(rough_steps[:-1], rough_steps[1:])[0, 1]) < 0.1


def test_a_smooth_die_adds_no_white_noise_to_the_rate():
    """The gradient law at 300 K, 10 s, drift σ = 0.1 K over τ = 100 s, the same thermal draws in each run.

    Held 1 ms, the drift's jumps are white noise on the rate: ARW ≥ 1.5× the drift-free one (measured
    2.5× over 20 s, bench/drift_smoothing.py); through a die of τ_th = 5 s within 5 % of it (measured
    1.003). Least squares, less sensitive: 1.012 and 1.000 (the bench).
    """
    from gyro_sim.loop.members import Members
    from gyro_sim.tools.characterize import ALLAN_IMU_RATE, Setup, allan_config
    from gyro_sim.tools.figures_of_merit import output_allan

    setup = Setup.of("gradient")

    def arw(drift_std, thermal_time):
        base = allan_config(setup, 10.0, 300.0, drift_std)
        cfg = LoopConfig.from_files(*setup.files, overrides={**base.values, "drift.thermal_time": thermal_time})
        chunks = []
        Members([cfg]).run(chunk=65_536, mean_every=cfg.imu_periods,
                           on_chunk=lambda _, samples: chunks.append(samples[0, :, 0].copy()))
        return output_allan(np.concatenate(chunks) * cfg.physical.omega0, ALLAN_IMU_RATE, cfg).arw_deg_sqrt_h

    free, held, smooth = arw(0.0, 0.0), arw(0.1, 0.0), arw(0.1, 5.0)
    assert held > 1.5 * free, (free, held)
    assert smooth == pytest.approx(free, rel=0.05), (free, smooth)
