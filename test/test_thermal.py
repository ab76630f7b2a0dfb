"""Thermomechanical noise: its PSD, its full-rank discretisation and the rate limit it sets."""

import numpy as np
import pytest

from gyro_sim.core.plant import rk4_matrices, state_matrices
from gyro_sim.core.thermal import BOLTZMANN, DEG_PER_ROOT_HOUR, arw_limit, equivalent_temperature, force_psd
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.loop.schema import SCHEMA
from gyro_sim.loop.simulate import simulate


def config(**values):
    return LoopConfig.from_values(SCHEMA.resolve(list(values.items())))


def noise_samples(cfg):
    """w_k = x_{k+1} − Φ x_k − Γ u_k of a recorded run: what the plant added beyond its RK4 step."""
    run = simulate(cfg)
    phi, gamma = rk4_matrices(cfg.plant, cfg.dt, cfg.substeps)
    following = np.vstack([run.state[1:], run.final_state])
    return following - run.state @ phi.T - run.control @ gamma.T


def test_force_psd_is_2_kB_T_D_from_simulated_samples():
    """The velocity increments' covariance / h is the two-sided PSD 2·k_B·T·d (5 %, every entry)."""
    cfg = config(**{"law": "dull", "horizon": 400.0, "noise.temperature": 300.0, "disturbance.seed": 7})
    w = noise_samples(cfg)  # 400,000 periods
    h = cfg.dt
    p = cfg.physical
    # back to SI: force = m·q0·ω0² · (per-mass force); one period lasts h/ω0 seconds
    force_unit, period_s = p.mass * p.q0 * p.omega0**2, h / p.omega0
    psd_si = np.cov(w[:, 2:].T) / h**2 * force_unit**2 * period_s
    expected = 2.0 * BOLTZMANN * 300.0 * cfg.plant.damping * p.mass * p.omega0  # 2 k_B T d [N²/Hz]
    assert expected[0, 0] == pytest.approx(2.0 * BOLTZMANN * 300.0 * 1.2 * 1.8e-6, rel=1e-12)
    assert np.abs(psd_si / expected - 1.0).max() < 0.05, psd_si / expected
    # white: consecutive periods uncorrelated (|r| < 4/√n)
    for axis in (2, 3):
        r = np.corrcoef(w[:-1, axis], w[1:, axis])[0, 1]
        assert abs(r) < 4.0 / np.sqrt(len(w))
    # continuous noise, not a held force: the positions move too, by S·h³/3, correlated √3/2 with the velocities
    s = force_psd(cfg.plant, cfg.physical, 300.0)
    position = np.cov(w[:, :2].T)
    assert position[0, 0] / (s[0, 0] * h**3 / 3.0) == pytest.approx(1.0, abs=0.05)
    assert np.corrcoef(w[:, 0], w[:, 2])[0, 1] == pytest.approx(np.sqrt(3.0) / 2.0, abs=0.01)
    assert np.linalg.matrix_rank(np.cov(w.T) / np.sqrt(np.outer(w.var(0), w.var(0)))) == 4


def test_no_temperature_no_noise():
    cfg = config(**{"horizon": 0.5})
    assert cfg.thermal is None
    assert np.abs(noise_samples(cfg)).max() < 1e-12


def test_paper_noise_is_the_device_at_650_million_kelvin():
    nominal = config(**{"variation.damping": 0.0})
    assert equivalent_temperature(1.0, nominal.dt, nominal.plant, nominal.physical) == pytest.approx(6.52e8, rel=1e-3)


def exact_discretisation(a, b, psd, h):
    """(Φ, Γ, Q) of ẋ = A x + B u + B w by Van Loan's block exponentials, e^M from an eigendecomposition."""
    def expm(m):
        values, vectors = np.linalg.eig(m)
        return (vectors @ np.diag(np.exp(values)) @ np.linalg.inv(vectors)).real

    n = len(a)
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n], big[:n, n:], big[n:, n:] = -a, b @ psd @ b.T, a.T
    e = expm(big * h)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n:] = a, b
    gamma = expm(aug * h)[:n, n:]
    return phi, gamma, 0.5 * (q + q.T)


def test_thermal_limit_equals_the_sampled_data_fisher_information():
    """N of ``arw_limit`` against the Fisher information on Ω_z of x_{k+1} = Φ x_k + Γ u_k + w_k (2 %)."""
    cfg = config(**{"noise.temperature": 300.0})
    plant, h, p = cfg.plant, cfg.dt, cfg.physical
    psd = force_psd(plant, p, 300.0)
    ref = cfg.reference
    t = np.arange(100_000) * h  # 100 time units: ~95 periods of each axis
    arg = np.outer(t, ref.frequency) + ref.phase
    q, v = ref.amplitude * np.cos(arg), -ref.amplitude * ref.frequency * np.sin(arg)
    acc = -ref.amplitude * ref.frequency**2 * np.cos(arg)
    x = np.hstack([q, v])

    def means(omega):
        a, b = state_matrices(type(plant)(plant.damping, plant.stiffness, omega))
        phi, gamma, q_cov = exact_discretisation(a, b, psd, h)
        # the feed-forward force that drives the reference exactly, held over the period
        u = acc - (x @ a.T)[:, 2:]
        return x @ phi.T + u @ gamma.T, q_cov

    delta = 1e-6
    omega = float(plant.omega_z)
    u_fixed = acc - (x @ state_matrices(plant)[0].T)[:, 2:]
    slopes = []
    for sign in (1.0, -1.0):
        a, b = state_matrices(type(plant)(plant.damping, plant.stiffness, omega + sign * delta))
        phi, gamma, _ = exact_discretisation(a, b, psd, h)
        slopes.append(x @ phi.T + u_fixed @ gamma.T)
    dmu = (slopes[0] - slopes[1]) / (2.0 * delta)
    _, q_cov = means(omega)
    information = np.einsum("ki,ij,kj->", dmu, np.linalg.inv(q_cov), dmu)  # per (non-dimensional Ω_z)²
    # per second of physical time and per (rad/s)²: Ω_z = ω0·Ω', the run lasts 100/ω0 s
    rate = information / p.omega0**2 / (len(t) * h / p.omega0)
    fisher_n = 1.0 / np.sqrt(rate)
    limit = arw_limit(ref.amplitude, ref.frequency, ref.phase, psd, p)
    assert limit == pytest.approx(fisher_n, rel=0.02)
    # the paper's device (nominal damping, d_xy = 0) at 300 K: THERMAL.md's 0.206 °/√h
    nominal = config(**{"variation.damping": 0.0, "variation.coupling": -1.0})
    n0 = arw_limit(ref.amplitude, ref.frequency, ref.phase, force_psd(nominal.plant, nominal.physical, 300.0),
                   nominal.physical)
    assert n0 * DEG_PER_ROOT_HOUR == pytest.approx(0.206, abs=0.0005)


def test_least_squares_reaches_the_thermal_limit():
    """Ω̂_z error over 100 seeds at 300 K after 20 ms: RMS 0.9–1.25 × the limit N/√T (100 seeds: ±7 % of 1σ)."""
    horizon = 20.0
    cfgs = [config(**{"horizon": horizon, "noise.temperature": 300.0, "estimator.method": "least_squares",
                      "disturbance.seed": seed}) for seed in range(100)]
    members = Members(cfgs)
    members.run()
    c = cfgs[0]
    limit = arw_limit(c.reference.amplitude, c.reference.frequency, c.reference.phase,
                      force_psd(c.plant, c.physical, 300.0), c.physical) / np.sqrt(horizon / c.physical.omega0)
    error = (members.final_theta[:, 6] - c.plant.omega_z) * c.physical.omega0  # rad/s
    ratio = np.sqrt(np.mean(error**2)) / limit
    assert 0.9 < ratio < 1.25, ratio


@pytest.mark.slow
def test_the_rate_output_reaches_the_thermal_limit_in_its_allan_deviation():
    """Least squares at 300 K, 4 seeds × 1 s of physical time, the rate output with a 1 ms memory.

    Its ARW, fitted on the Allan deviation's −1/2 slope past 20 memories (10 kHz samples), over the
    thermal limit: the seeds' geometric mean within 0.9–1.1 (one seed's fit is good to ~±7 %: its 68 %
    interval; four give ~±3.5 %).
    """
    from gyro_sim.loop.bound import thermal_arw_limit
    from gyro_sim.tools.figures_of_merit import WHITE_FROM_MEMORIES, allan

    memory = 1.0  # time units = ms
    cfgs = [config(**{"horizon": 1000.0, "estimator.method": "least_squares", "correction.gamma": [100.0] * 3,
                      "noise.temperature": 300.0, "estimator.output_time": memory, "disturbance.seed": seed})
            for seed in range(4)]
    members = Members(cfgs)
    chunks = []
    members.run(mean_every=100, on_chunk=lambda _, samples: chunks.append(samples[:, :, 0].copy()), chunk=65536)
    means = np.concatenate(chunks, axis=1) * cfgs[0].physical.omega0  # rad/s at 10 kHz
    assert means.shape == (4, 10_000)
    limit = thermal_arw_limit(cfgs[0]) * DEG_PER_ROOT_HOUR
    assert limit == pytest.approx(0.221, abs=0.001)
    skip = int(5 * memory * 10)
    ratios = [allan(row[skip:], 1e4, white_from_s=WHITE_FROM_MEMORIES * 1e-3 * memory).arw_deg_sqrt_h / limit
              for row in means]
    ratio = float(np.exp(np.mean(np.log(ratios))))
    assert 0.9 < ratio < 1.1, ratios


def test_the_rate_output_has_a_finite_memory():
    """A rate step of +5 rad/s at t = 3 (noise-free, memory 1): the output follows it as a low-pass.

    30–70 % of the step one memory later, within 0.2 % of it after 7 (measured 42 % and 0.15 %), while
    the estimate itself (λ = 1, all the data) is still 15 % short of it.
    """
    cfg = config(**{"horizon": 10.0, "estimator.method": "least_squares", "correction.gamma": [100.0] * 3,
                    "estimator.output_time": 1.0, "rate.profile": "step", "rate.amplitude": 5.0, "rate.start": 3.0})
    run = simulate(cfg)
    omega0 = cfg.physical.omega0
    output = run.rate_output[:, 0] * omega0
    before, after = output[2999], output[-1]
    assert before == pytest.approx(10.0, abs=1e-4) and after == pytest.approx(15.0, abs=0.01)
    assert 0.3 < (output[3999] - before) / 5.0 < 0.7
    assert run.estimates[-1, 6] * omega0 < 14.25


@pytest.mark.ros
def test_the_run_summary_states_the_limit_and_the_efficiency_of_its_1sigma():
    """The summary that gyro_run, gyro_analyze and gyro_simulate print states the limit and the efficiency.

    At 300 K, 40 ms, least squares' final 1σ is within 10 % of the limit N/√T (measured 0.97), and not
    below it by more than its σ̂'s own error.
    """
    from gyro_sim.loop.metrics import format_summary, summarize

    cfg = config(**{"horizon": 40.0, "estimator.method": "least_squares", "correction.gamma": [100.0] * 3,
                    "noise.temperature": 300.0})
    m = summarize(simulate(cfg), cfg)
    th = m.estimates.thermal
    assert th.arw_limit_deg_sqrt_h == pytest.approx(0.221, abs=0.001)
    assert th.stddev_limit_rad_s == pytest.approx(th.arw_limit_rad_sqrt_s / np.sqrt(0.04), rel=1e-12)
    assert 0.9 < th.efficiency < 1.02
    assert "thermal ARW limit at 300 K: 0.221 °/√h" in format_summary(m)
    assert summarize(simulate(config(**{"horizon": 1.0})), config(**{"horizon": 1.0})).estimates.thermal is None


@pytest.mark.parametrize("preset", ["paper_300k", "vacuum_q1e4", "large_drive"])
def test_each_gyro_preset_states_its_thermal_limit(preset):
    """config/gyros/*.yaml on config/abc.yaml: the limit its header states (to its 3 digits), and it runs."""
    import re
    from pathlib import Path

    from gyro_sim.loop.bound import thermal_arw_limit

    config_dir = Path(__file__).resolve().parents[1] / "config"
    path = config_dir / "gyros" / f"{preset}.yaml"
    stated = float(re.findall(r"limit[^:]*?:? ([0-9.]+) deg/sqrt\(h\)", path.read_text())[-1])
    cfg = LoopConfig.from_files(config_dir / "abc.yaml", path)
    assert cfg.thermal is not None and cfg.estimator_method == "least_squares"
    assert thermal_arw_limit(cfg) * DEG_PER_ROOT_HOUR == pytest.approx(stated, rel=5e-3)
    run = simulate(LoopConfig.from_files(config_dir / "abc.yaml", path, overrides={"horizon": 5.0}))
    assert np.isfinite(run.state).all() and np.isfinite(run.rate_output).all()  # 5 um with γ = 100 diverged
    assert abs(run.rate_output[-1, 0] * cfg.physical.omega0 - 10.0) < 0.01


@pytest.mark.parametrize("preset", ["paper_300k", "vacuum_q1e4", "large_drive"])
def test_a_gyro_preset_combines_with_law_ftr_given_after_it(preset):
    """config/gyros/<preset>.yaml then config/ftr.yaml, or config/gradient.yaml: that loop on that device.

    config/ftr.yaml resets the preset's correction, which law ftr does not use. The other order is one error
    that says which order works (issue 35: it said only that ftr does not correct).
    """
    from pathlib import Path

    from gyro_sim.core.parameters import ParameterError

    config_dir = Path(__file__).resolve().parents[1] / "config"
    path = config_dir / "gyros" / f"{preset}.yaml"
    cfg = LoopConfig.from_files(config_dir / "abc.yaml", path, config_dir / "ftr.yaml")
    alone = LoopConfig.from_files(config_dir / "abc.yaml", path)
    assert (cfg.law.name, cfg.estimator_method, cfg.correction_gains) == ("ftr", "demodulator", None)
    assert cfg.thermal is not None and np.array_equal(cfg.plant.damping, alone.plant.damping)
    with pytest.raises(ParameterError, match="give the law's overlay after it"):
        LoopConfig.from_files(config_dir / "abc.yaml", config_dir / "ftr.yaml", path)
    gradient = LoopConfig.from_files(config_dir / "abc.yaml", path, config_dir / "gradient.yaml")
    assert (gradient.law.name, gradient.estimator_method, gradient.correction_gains) == ("abc", "gradient", None)
    assert gradient.thermal is not None and np.array_equal(gradient.plant.damping, alone.plant.damping)


CHANGING = {
    "static": ({}, 300.0),
    "ramp": ({"rate.profile": "ramp", "rate.slope": 200.0, "rate.start": 5.0}, 300.0),
    "sine 2 Hz": ({"rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": 2.0}, 300.0),
    "sine 8 Hz": ({"rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": 8.0}, 300.0),
    "sine 16 Hz": ({"rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": 16.0}, 300.0),
    "sine 4 Hz, 0.01 rad/s": ({"rate.profile": "sine", "rate.amplitude": 0.01, "rate.frequency": 4.0}, 300.0),
    "step": ({"rate.profile": "step", "rate.amplitude": 5.0, "rate.start": 40.0}, 300.0),
    "ramp, paper's noise": ({"rate.profile": "ramp", "rate.slope": 200.0, "rate.start": 5.0}, 0.0),
    "step, paper's noise": ({"rate.profile": "step", "rate.amplitude": 5.0, "rate.start": 40.0}, 0.0),
}
"""Rate profiles and the temperature (0: the paper's randn noise instead) of the calibration test."""
CALIBRATED = {"static": (0.85, 1.15), "ramp": (0.85, 1.15), "sine 2 Hz": (0.85, 1.15), "sine 8 Hz": (0.85, 1.15),
              "sine 16 Hz": (0.85, 1.15), "sine 4 Hz, 0.01 rad/s": (0.8, 1.6), "step": (0.8, 1.15),
              "ramp, paper's noise": (0.75, 1.25), "step, paper's noise": (0.8, 1.6)}
"""Bounds of the RMS of (output − Ω_z)/1σ; measured 1.00, 0.98, 0.98, 0.95, 0.95, 1.31, 0.91, 1.06, 1.39."""


@pytest.mark.parametrize("case", list(CHANGING))
def test_the_output_1sigma_states_the_lag_of_a_changing_rate(case):
    """RMS of (output − Ω_z)/1σ over 3 seeds: least squares, 10 ms memory, from 60 ms (a step: 1 ms after it).

    A sine's run is one period. The output and Ω_z are both means over the output's 100-period samples.
    The 1σ's lag term (least_squares_output: o_τ against the rate extrapolated through the same fit over
    τ/2 and τ/4, with its own error bound) makes a 200 rad/s² ramp's 2 rad/s lag, 4,000× the noise at
    300 K, a stated error, and a sine's to the −3 dB frequency (16 Hz) at every phase. With the lag
    estimated over 2τ and 4τ alone (the last release) it was 3.6 at 4 Hz and 6.5 at 8 Hz near the lag's
    zero crossings; without any, the ramp's ratio was ~4,000. A step stays over-confident in its first
    ~1 ms (the lag estimates start at 0), and lags of a few output σ are stated by the quiet estimate
    alone (``QUIET_LAG``, 11–32 % off at 2–4 Hz): the small sine's and the paper noise's step's wider
    bounds. Measured: ``CALIBRATED``'s docstring.
    """
    profile, temperature = CHANGING[case]
    noise = {"noise.temperature": temperature} if temperature else {"disturbance.noise_std": 1.0}
    horizon = 60.0 + (1000.0 / float(profile["rate.frequency"]) if "rate.frequency" in profile else 90.0)
    cfgs = [config(**{"estimator.method": "least_squares", "correction.gamma": [100.0] * 3, "horizon": horizon,
                      **noise, **profile, "disturbance.seed": seed}) for seed in range(3)]
    samples = []
    Members(cfgs).run(mean_every=100, on_chunk=lambda _, chunk: samples.append(chunk.copy()), chunk=65536)
    out = np.concatenate(samples, axis=1)
    periods = np.arange(out.shape[1] * 100) * cfgs[0].dt
    t = periods[99::100]  # each sample's last period
    keep = t > (41.0 if "step" in case else 60.0)
    z = np.concatenate([(o[keep, 0] - c.rate.at(periods).reshape(-1, 100).mean(axis=1)[keep]) / o[keep, 1]
                        for o, c in zip(out, cfgs, strict=True)])
    low, high = CALIBRATED[case]
    assert low < float(np.sqrt(np.mean(z * z))) < high, float(np.sqrt(np.mean(z * z)))
