"""Benchmark: least squares' rate output against a sine rate, per forgetting λ and memory (not a test).

For each ``estimator.forgetting`` λ and ``estimator.output_time`` T, the pure loop (no noise, law abc with
the correction δ, as the datasheet's least squares) runs a 5 rad/s sine of the true rate at each
frequency; the rate output sampled at 1 kHz ('imu', the interval's last state) and the estimate Ω̂_z
('estimates', after the same data) are fitted in the last 40 % of the run (``sine_response``), and
``bandwidth`` reads the −3 dB frequency and the group delay (between the two lowest frequencies) off the
ratios and phases, as ``gyro_characterize`` does. Prints a markdown table.

    python bench/estimator_bandwidth.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gyro_sim.core.model import OMEGA_INDEX
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members
from gyro_sim.tools.cli import default_config
from gyro_sim.tools.figures_of_merit import bandwidth, sine_response

FREQUENCIES_HZ = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0)
LS = {"estimator.method": "least_squares", "correction.gamma": [100.0, 100.0, 100.0]}


def responses(forgetting: float, output_time: float, frequency_hz: float) -> tuple[tuple[float, float], ...]:
    """(ratio, phase [deg]) of the rate output ('imu') and of the estimate Ω̂_z ('estimates') at ``frequency_hz``."""
    periods = 6.0
    horizon = round(max(100.0, 1.0 + periods * 1000.0 / frequency_hz), 3)  # 1 time unit = 1 ms here
    cfg = LoopConfig.from_files(default_config(), overrides={
        **LS, "estimator.forgetting": forgetting, "estimator.output_time": output_time, "horizon": horizon,
        "rate.profile": "sine", "rate.amplitude": 5.0, "rate.frequency": frequency_hz})
    members = Members([cfg])
    every = cfg.imu_periods
    out: list[np.ndarray] = []
    estimate: list[float] = []

    def on_chunk(_: int, samples: np.ndarray) -> None:  # a chunk of one 'imu' interval: θ after its last state
        if samples.shape[1]:  # (the run's last, shorter chunk has none)
            out.append(samples[0, :, 0].copy())
            estimate.append(float(members.theta[0, OMEGA_INDEX]))

    members.run(chunk=every, mean_every=every, on_chunk=on_chunk)
    omega0 = cfg.physical.omega0
    rate_out, rate_est = np.concatenate(out) * omega0, np.array(estimate) * omega0
    ks = (np.arange(len(rate_out), dtype=np.int64) + 1) * every - 1  # each sample's last state
    t = ks * cfg.dt / omega0
    rate_in = cfg.rate.at_periods(ks) * omega0
    tail = 6 * len(t) // 10
    return tuple(sine_response(t[tail:], rate_in[tail:], y[tail:], frequency_hz) for y in (rate_out, rate_est))


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="λ = 1 and 0.999 at T = 10 only")
    args = parser.parse_args()
    settings = [(1.0, 10.0), (0.999, 10.0)] if args.quick else [
        (1.0, 10.0), (1.0, 5.0), (1.0, 2.5), (0.9999, 10.0), (0.999, 10.0), (0.999, 5.0), (0.99, 10.0)]
    print("| λ | output_time T [ms] | 'imu' −3 dB [Hz] | 'imu' delay [ms] | Ω̂ −3 dB [Hz] | Ω̂ delay [ms] | wall [s] |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for forgetting, output_time in settings:
        start = time.perf_counter()
        both = [responses(forgetting, output_time, f) for f in FREQUENCIES_HZ]
        cells = []
        for which in (0, 1):
            ratios, phases = (np.array([b[which][n] for b in both]) for n in (0, 1))
            bw = bandwidth(np.array(FREQUENCIES_HZ), ratios, phases)
            if np.isfinite(bw.f3db_hz):
                cells += [f"{bw.f3db_hz:.1f}", f"{1e3 * bw.group_delay_s:.2f}"]
            elif ratios[0] < 1.0 / np.sqrt(2.0):  # below −3 dB from the lowest frequency on (λ = 1: all the data)
                cells += [f"< {FREQUENCIES_HZ[0]:g} (ratio {ratios[0]:.3f} at {FREQUENCIES_HZ[0]:g} Hz)", "—"]
            else:  # above −3 dB up to the highest frequency
                cells += [f"> {FREQUENCIES_HZ[-1]:g} (ratio {ratios[-1]:.3f} there)", f"{1e3 * bw.group_delay_s:.2f}"]
        print(f"| {forgetting:g} | {output_time:g} | {' | '.join(cells)} | {time.perf_counter() - start:.0f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
