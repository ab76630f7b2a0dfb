"""The datasheet's methods on signals whose answer is known (the method, not only the code)."""

import numpy as np

from gyro_sim.tools.figures_of_merit import allan, bandwidth, scale_factor, sine_response


def test_white_rate_noise_gives_back_its_angle_random_walk():
    """White noise of std σ at fs: N = σ/√fs; through allantools' ADEV within 10 %."""
    fs, sigma = 1e5, 0.3  # Hz, rad/s
    rate = 10.0 + sigma * np.random.default_rng(3).standard_normal(400_000)
    got = allan(rate, fs)
    expected = sigma / np.sqrt(fs) * (180 / np.pi) * 60  # °/√h
    assert abs(got.arw_deg_sqrt_h / expected - 1) < 0.10, (got.arw_deg_sqrt_h, expected)
    assert not got.floor_reached  # white noise only: no flicker floor within the run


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


def test_gyro_characterize_quick_writes_the_datasheet_and_its_figures(tmp_path, mplcleanup):
    """--quick (a fifth of the lengths, three sines), least squares: through the graph, recorded."""
    import json

    from gyro_sim.tools.characterize import main

    assert main(["--out", str(tmp_path), "--methods", "least_squares", "--quick"]) == 0
    [sheet] = json.loads((tmp_path / "datasheet.json").read_text())
    assert abs(sheet["scale_factor"]["scale_factor"] - 1.0) < 1e-6  # noise-free staircase: exact
    ratios = sheet["bode"]["amplitude_ratio"]
    assert ratios[0] > ratios[-1] and all(p < 0 for p in sheet["bode"]["phase_deg"])  # a low-pass that lags
    assert sheet["allan"]["arw_deg_sqrt_h"] > 0
    assert "| angle random walk [°/√h] |" in (tmp_path / "datasheet.md").read_text()
    for name in ("allan.png", "bode.png"):
        assert (tmp_path / name).stat().st_size > 20_000
    assert (tmp_path / "bags" / "least_squares_allan" / "metadata.yaml").is_file()
