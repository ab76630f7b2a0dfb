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
