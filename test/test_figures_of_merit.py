"""The datasheet's methods on signals whose answer is known (the method, not only the code)."""

from pathlib import Path

import numpy as np
import pytest

from gyro_sim.tools.figures_of_merit import allan, bandwidth, scale_factor, sine_response


def test_white_rate_noise_gives_back_its_angle_random_walk():
    """White noise of std σ at fs: N = σ/√fs; through allantools' ADEV within 10 %."""
    fs, sigma = 1e5, 0.3  # Hz, rad/s
    rate = 10.0 + sigma * np.random.default_rng(3).standard_normal(400_000)
    got = allan(rate, fs)
    expected = sigma / np.sqrt(fs) * (180 / np.pi) * 60  # °/√h
    assert abs(got.arw_deg_sqrt_h / expected - 1) < 0.10, (got.arw_deg_sqrt_h, expected)
    assert not got.flicker  # white noise only: no flicker floor within the run


def test_a_rate_random_walk_is_read_with_its_interval():
    """White noise N plus a random walk K (10⁶ samples at 100 Hz): K and the intervals.

    K within 10 % (measured +5 %: the lower rising points still carry some white noise), its 68 %
    interval around it and 2–50 % wide; the bias instability's interval brackets it (the minimum's χ²
    interval with its EDF).
    """
    fs, n, k = 100.0, 1e-4, 1e-5  # Hz, rad/√s, rad/s/√s: the slopes cross at τ = √3 N/K = 17 s
    rng = np.random.default_rng(5)
    white, walk = rng.standard_normal(1_000_000), rng.standard_normal(1_000_000)
    rate = n * np.sqrt(fs) * white + np.cumsum(k / np.sqrt(fs) * walk)
    got = allan(rate, fs)
    expected = k * (180 / np.pi) * 3600 * 60  # °/h/√h
    low, high = got.rate_random_walk_interval_deg_h_sqrt_h
    value = got.rate_random_walk_deg_h_sqrt_h
    assert low < value < high and 0.02 < (high - low) / value < 0.5, (low, value, high)
    assert abs(value / expected - 1) < 0.1, (value, expected)
    assert got.floor_reached and not got.flicker  # a significant rise, but a crossover: no flicker floor
    b_low, b_high = got.bias_instability_interval_deg_h
    assert b_low < got.bias_instability_deg_h < b_high < 2 * got.bias_instability_deg_h


@pytest.mark.slow
def test_the_68_percent_intervals_cover_the_truth_in_60_to_76_percent_of_runs():
    """A Monte Carlo of the procedure on its model: 300 runs of white noise N plus a random walk K.

    Measured (fixed seeds): the ARW's interval covers N in 72 % of 400 runs (its fit is 0.16 % accurate); K's
    (the random walk's EDF at the rising points' median) in 71 % of the 342 of 400 that have a +1/2 slope
    (the others give no K). Before: K's interval, with white noise's EDF, covered 54 %.
    """
    fs, n, k = 100.0, 1e-4, 1e-5
    truth_n, truth_k = n * (180 / np.pi) * 60, k * (180 / np.pi) * 3600 * 60
    covered_n = covered_k = given_k = 0
    runs = 300
    for seed in range(runs):
        rng = np.random.default_rng(100 + seed)
        white, walk = rng.standard_normal(200_000), rng.standard_normal(200_000)
        rate = n * np.sqrt(fs) * white + np.cumsum(k / np.sqrt(fs) * walk)
        got = allan(rate, fs)
        low, high = got.arw_interval_deg_sqrt_h
        covered_n += low <= truth_n <= high
        low, high = got.rate_random_walk_interval_deg_h_sqrt_h
        if np.isfinite(got.rate_random_walk_deg_h_sqrt_h):
            given_k += 1
            covered_k += low <= truth_k <= high
    assert given_k >= 0.8 * runs
    assert 0.60 <= covered_k / given_k <= 0.76, (covered_k, given_k)
    assert 0.60 <= covered_n / runs <= 0.76, covered_n


def pink(n, rng):
    """Flicker frequency noise, PSD ∝ 1/f from 1/n to 1/2 cycles a sample, of unit std."""
    f = np.fft.rfftfreq(n)
    spectrum = np.fft.rfft(rng.standard_normal(n))
    spectrum[0] = 0.0
    spectrum[1:] /= np.sqrt(f[1:])
    x = np.fft.irfft(spectrum, n)
    return x / x.std()


def test_the_bias_instability_is_a_floor_only_on_flicker():
    """IEEE 952's ÷0.664 only on a flicker (zero-slope) region; elsewhere min σ/0.664 is an upper bound.

    White noise, 50 runs of 2¹⁵ samples: the rule finds a floor in none (the old rule — any rise after
    the minimum — in 5 of them: one low-EDF point up was "a floor"). Flicker + white, 10 runs of 2¹⁸:
    a floor in every one, its level within 15 % of √(2 ln 2 · h₋₁) (h₋₁ = σ²/ln(n/2) of the generated
    1/f noise; measured 0.93–1.11). White + random walk: a significant rise, no floor (the test above).
    """
    rng = np.random.default_rng(1)
    white = [allan(rng.standard_normal(2**15), 100.0) for _ in range(50)]
    assert sum(a.flicker for a in white) <= 1
    assert sum(int(np.argmin(a.adev_rad_s)) < len(a.adev_rad_s) - 1 for a in white) >= 3
    rng = np.random.default_rng(11)
    n = 2**18
    expected = 0.01 * np.sqrt(2 * np.log(2) / np.log(n / 2))  # rad/s
    for _ in range(10):
        got = allan(0.01 * rng.standard_normal(n) + 0.01 * pink(n, rng), 100.0)
        assert got.flicker and got.measured
        floor = got.bias_instability_deg_h * 0.664 / (180 / np.pi * 3600)
        assert floor == pytest.approx(expected, rel=0.15)


def test_a_flat_stretch_inside_the_outputs_memory_is_not_a_flicker_floor():
    """A curve flat at τ = 10–80 ms (a 10 ms output's own plateau), then −1/2: no floor past white_from_s.

    The good front end's datasheet read this plateau as a "bias instability 423 °/h" flicker floor.
    """
    from gyro_sim.tools.figures_of_merit import allan_figures

    taus = 0.01 * 2.0 ** np.arange(13)
    adev = np.where(taus < 0.1, 1e-3, 1e-3 * np.sqrt(0.08 / taus))
    edf = np.full(taus.shape, 1000.0)
    assert allan_figures(taus, adev, edf, white_from_s=0.0).flicker  # the rule sees the plateau …
    past = allan_figures(taus, adev, edf, white_from_s=0.2)  # … but not past the memory
    assert not past.flicker and past.bias_instability_deg_h == pytest.approx(adev[-1] / 0.664 * 180 / np.pi * 3600)


def test_the_bias_instability_interval_covers_a_flicker_floor():
    """The 68 % interval of a flicker floor's bias instability covers the exact floor in 60–76 % of 100 runs.

    White + the model's 1/f (``gyro_sim.core.flicker``, floor 1, white 1 a sample at 100 Hz, 2¹⁵ samples);
    the truth is the exact σ(τ) (white and ``flicker_adev``) averaged in log over the points the rule picked.
    Before: the most certain point's white-noise EDF, which covered 6 % (issue 34).
    """
    from gyro_sim.core.flicker import FlickerStream, flicker_adev
    from gyro_sim.tools.figures_of_merit import BIAS_INSTABILITY_FACTOR, DEG, flicker_region

    n, fs = 2**15, 100.0
    rng = np.random.default_rng(2)
    covered = given = 0
    for run in range(100):
        flicker = FlickerStream(1.0, 1e-3, 500 + run).samples(10 * n - 1).reshape(n, 10).mean(axis=1)
        got = allan(rng.standard_normal(n) + flicker, fs)
        if not got.flicker:
            continue
        given += 1
        region = flicker_region(np.gradient(np.log(got.adev_rad_s), np.log(got.taus_s)), got.edf)
        taus = got.taus_s[region]
        exact = np.sqrt(1.0 / (taus * fs) + flicker_adev(1.0, taus) ** 2)
        truth = float(np.exp(np.mean(np.log(exact)))) / BIAS_INSTABILITY_FACTOR * DEG * 3600.0
        low, high = got.bias_instability_interval_deg_h
        covered += low <= truth <= high
    assert given >= 95, given
    assert 0.60 <= covered / given <= 0.76, (covered, given)


def test_a_first_order_lag_gives_back_its_corner_frequency():
    """Sines through y' = (x − y)/T: the −3 dB frequency 1/(2πT) within 5 %, delay T at low f."""
    tc, fs = 1e-3, 1e6  # time constant [s], sample rate [Hz]
    freqs = np.array([20.0, 40.0, 80.0, 160.0, 320.0, 640.0])
    ratios, phases = [], []
    for f in freqs:
        t = np.arange(int(6 / f * fs)) / fs
        x = 10.0 + 5.0 * np.sin(2 * np.pi * f * t)
        y = np.empty_like(x)
        y[0] = 10.0 + 5.0 / np.sqrt(1 + (2 * np.pi * f * tc) ** 2) * np.sin(-np.arctan(2 * np.pi * f * tc))
        a = np.exp(-1 / (fs * tc))
        for k in range(1, len(x)):  # exact discretisation of the lag for a held input
            y[k] = a * y[k - 1] + (1 - a) * x[k - 1]
        half = len(t) // 2
        r, p = sine_response(t[half:], x[half:], y[half:], f)
        ratios.append(r)
        phases.append(p)
    bw = bandwidth(freqs, np.array(ratios), np.array(phases))
    assert abs(bw.f3db_hz * 2 * np.pi * tc - 1) < 0.05, bw
    assert abs(bw.group_delay_s / tc - 1) < 0.05, bw


def test_a_perfect_sensor_has_scale_factor_one():
    rates = np.array([-100.0, -50.0, 0.0, 50.0, 100.0])
    sf = scale_factor(rates, rates.copy(), 100.0)
    assert abs(sf.scale_factor - 1.0) < 1e-12 and abs(sf.bias) < 1e-12 and sf.nonlinearity_ppm < 1e-6  # lstsq rounding
    bent = scale_factor(rates, rates + 1e-3 * rates**2 / 100, 100.0)  # a known bow: 0.1 rad/s at full scale
    assert 300 < bent.nonlinearity_ppm < 700


@pytest.mark.slow
def test_gyro_characterize_quick_writes_the_datasheet_and_its_figures(tmp_path, mplcleanup):
    """--quick (a fifth of the lengths, three sines, a 2 s Allan run at 300 K), least squares, recorded."""
    import json

    from gyro_sim.tools.characterize import main

    assert main(["--out", str(tmp_path), "--methods", "least_squares", "--quick"]) == 0
    [sheet] = json.loads((tmp_path / "datasheet.json").read_text())
    assert abs(sheet["scale_factor"]["scale_factor"] - 1.0) < 1e-6  # noise-free staircase: exact
    ratios = sheet["bode"]["amplitude_ratio"]
    assert ratios[0] > ratios[-1] and all(p < 0 for p in sheet["bode"]["phase_deg"])  # a low-pass that lags
    allan_sheet = sheet["allan"]
    assert allan_sheet["temperature_k"] == 300.0 and allan_sheet["seconds"] == 2.0
    assert 0.7 < allan_sheet["efficiency"] <= 1.3  # 2 s only: the interval is ±10–15 %
    table = (tmp_path / "datasheet.md").read_text()
    assert "| angle random walk [°/√h] (68 % interval) |" in table
    limit = allan_sheet["limit_deg_sqrt_h"] or allan_sheet["thermal_limit_deg_sqrt_h"]
    low, high = allan_sheet["arw_interval_deg_sqrt_h"]  # the efficiency's interval is the ARW's, turned over
    assert f"; {allan_sheet['efficiency']:.2f} ({limit / high:.2f}–{limit / low:.2f}) |" in table
    for name in ("allan.png", "bode.png"):
        assert (tmp_path / name).stat().st_size > 20_000
    # the bags of the first staircase run and of the Allan run only: 2.5 GB for four methods before
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == ["least_squares_allan", "least_squares_sf_-100"]
    assert sum(f.stat().st_size for f in (tmp_path / "bags").rglob("*") if f.is_file()) < 25_000_000
    # Kalibr's file: the noise density is the ARW in rad/s/√Hz
    import yaml

    kalibr = yaml.safe_load((tmp_path / "imu_least_squares.yaml").read_text())
    assert kalibr["rostopic"] == "/imu" and kalibr["update_rate"] == 100
    assert kalibr["gyroscope_noise_density"] == pytest.approx(
        allan_sheet["arw_deg_sqrt_h"] / (180 / np.pi * 60), rel=1e-5)
    assert kalibr["gyroscope_random_walk"] > 0
    # the bag of the imu stream, read by the mcap ROS 2 decoder, and an independent overlapping ADEV of it
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    [path] = (tmp_path / "bags" / "least_squares_allan").glob("*.mcap")
    with open(path, "rb") as f:
        imu = [msg for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages() if channel.topic == "/imu"]
    assert len(imu) == 200
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in imu])
    assert np.all(np.diff(stamps) == 10_000_000)  # 100 Hz of physical time
    rate = np.array([m.angular_velocity.z for m in imu])[round(allan_sheet["settle_s"] * 100):]
    assert all(m.angular_velocity_covariance[8] > 0 for m in imu)
    phase = np.concatenate([[0.0], np.cumsum(rate)]) / 100.0
    for tau, adev in zip(allan_sheet["taus_s"], allan_sheet["adev_rad_s"], strict=True):
        m = round(tau * 100)
        second = phase[2 * m:] - 2 * phase[m:-m] + phase[:-2 * m]
        assert np.sqrt(np.mean(second**2) / 2) / tau == pytest.approx(adev, rel=1e-9)


def test_a_preset_keeps_what_it_sets_of_a_methods_overrides():
    """gyro_characterize --config: large_drive's correction.gamma (4, its Euler step's bound) is not replaced by 100."""
    from conftest import CONFIG

    from gyro_sim.loop.config import LoopConfig
    from gyro_sim.tools.characterize import Setup

    preset = CONFIG / "gyros" / "large_drive.yaml"
    setup = Setup.of("least_squares", [preset])
    assert setup.files[-1] == preset and "correction.gamma" not in setup.overrides
    cfg = LoopConfig.from_files(*setup.files, overrides=setup.overrides)
    assert cfg.estimator_method == "least_squares" and cfg.correction_gains is not None
    assert cfg.correction_gains.gamma_d == 4.0
    assert Setup.of("least_squares").overrides["correction.gamma"] == [100.0, 100.0, 100.0]


@pytest.mark.parametrize(("law", "start_s", "low", "high"), [("ftr", 0.151, 0.8, 1.25), ("abc", 0.051, 0.3, 0.45)])
def test_gyro_simulate_leaves_the_start_up_out_of_the_arw(tmp_path, capsys, law, start_s, low, high):
    """The ARW line of ``gyro_simulate --rate-out`` at 300 K: the start-up is not in the fit (issue 34).

    With it, FTR read 1.3 °/√h, "efficiency 0.07" (the rest of the run: 0.086, its limit 0.0857) and the
    gradient law 233 °/√h (0.61). The rule (``allan_start_s``): estimator.prior_time + the law's lock time
    + 5 output memories. 5 s at seed 0 (deterministic): FTR 0.83–1.10 over seeds 1–4, the gradient law ~0.37.
    """
    import re

    from gyro_sim.tools.simulate import main as gyro_simulate

    config = Path(__file__).resolve().parents[1] / "config"
    hot = tmp_path / "300k.yaml"
    hot.write_text("/**:\n  ros__parameters:\n    noise.temperature: 300.0\n")
    files = [config / "abc.yaml", *([config / "ftr.yaml"] if law == "ftr" else []), hot]
    assert gyro_simulate([*map(str, files), "--horizon", "5000", "--rate-out", str(tmp_path / "r.csv"),
                          "--quiet"]) == 0
    [line] = [x for x in capsys.readouterr().out.splitlines() if x.startswith("thermal ARW limit")]
    assert f"(Allan from t = {start_s:g} s, the start-up left out; τ >= 0.2 s)" in line, line
    found = re.search(r"efficiency ([0-9.]+) \(68 %: ([0-9.]+)–([0-9.]+)\)", line)
    assert found, line  # never bare: a short run's efficiency is read with its interval (issue 34)
    efficiency, below, above = map(float, found.groups())
    assert low <= efficiency <= high and below < efficiency < above, line
