"""The loop behind a pick-off: measured position only, an ADC, and the Kalman filter's honest 1σ."""

from pathlib import Path

import numpy as np
import pytest

from gyro_sim.core.model import to_vector
from gyro_sim.core.parameters import ParameterError
from gyro_sim.core.readout import drive_lines, fisher_rate, readout_psd
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import drive, readout_arw_limit, run_arw_limit, thermal_arw_limit
from gyro_sim.loop.config import LoopConfig
from gyro_sim.loop.members import Members

ABC = Path(__file__).resolve().parents[1] / "config" / "abc.yaml"
MEASURED = {"noise.temperature": 300.0, "estimator.method": "kalman"}
FTR_PICKOFF = ABC.parent / "ftr_pickoff.yaml"


def measured(position_noise, **overrides):
    return LoopConfig.from_files(ABC, overrides={**MEASURED, "readout.position_noise": position_noise, **overrides})


def rate_output(cfgs, every=1000):
    """The members' rate output and its 1σ [rad/s] every ``every`` periods, and the members."""
    members = Members(cfgs)
    chunks = []
    members.run(chunk=65_536, mean_every=every, on_chunk=lambda _, samples: chunks.append(samples.copy()))
    out = np.concatenate(chunks, axis=1) * cfgs[0].physical.omega0
    return out[:, :, 0], out[:, :, 1], members


@pytest.mark.parametrize(("position_noise", "correction"), [(1e-14, 0.0), (1e-13, 100.0)])
def test_the_filters_1sigma_is_calibrated_over_eight_seeds(position_noise, correction):
    """RMS of (Ω̂ − Ω)/1σ within 0.85–1.15 over 8 seeds × 100 ms (measured 0.99 / 1.01 over 4 × 1 s).

    The rate output each 1 ms from 10 ms on (10 memories: ~800 independent samples); the 1σ is the error's
    under a constant rate (``rate_variance_step``), not the filter's P_ΩΩ, which holds the random walk
    that gives it its memory (≈ 2× the variance). At 1e-13 with the controller's correction δ, as the
    presets run (measured 0.91). The state never left its bounds, no sample clipped.
    """
    cfgs = [measured(position_noise, horizon=100.0, **{"disturbance.seed": seed, "correction.gamma": [correction] * 3})
            for seed in range(8)]
    rate, sd, members = rate_output(cfgs)
    z = (rate[:, 10:] - 10.0) / sd[:, 10:]
    assert 0.85 < float(np.sqrt(np.mean(z**2))) < 1.15, np.sqrt(np.mean(z**2, axis=1))
    assert (members.metric("diverged_at") < 0).all() and (members.metric("position_clipped") == 0).all()
    # and what the filter says is what the bound allows: 1σ of a 10 ms memory, N/√(2T), within 15 %
    limit = readout_arw_limit(cfgs[0], position_noise)
    assert float(np.median(sd[:, 10:])) == pytest.approx(limit / np.sqrt(2 * 0.01), rel=0.15)


@pytest.mark.slow
def test_the_arw_through_a_good_pick_off_is_at_its_limit():
    """10 s at 1e-14 m/√Hz and 300 K: the rate output's ARW within 0.85–1.2 × the bound 1.03 °/√h.

    The bound is the measured model's (thermal + readout, the 2×2 form), not the full-state 0.221;
    the target of issue 33. Measured 1.13 × over 5 s with a 20-bit ADC (gyro_simulate).
    """
    from gyro_sim.tools.characterize import ALLAN_IMU_RATE
    from gyro_sim.tools.figures_of_merit import output_allan

    cfg = measured(1e-14, horizon=10_000.0, **{"imu.rate": ALLAN_IMU_RATE})
    rate, _, _ = rate_output([cfg], cfg.imu_periods)
    limit = run_arw_limit(cfg) * DEG_PER_ROOT_HOUR
    assert limit == pytest.approx(1.031, rel=2e-3)
    ratio = output_allan(rate[0], ALLAN_IMU_RATE, cfg).arw_deg_sqrt_h / limit
    assert 0.85 <= ratio <= 1.2, ratio


def test_an_adc_rounds_and_counts_what_it_clips(tmp_path, capsys):
    """16 bits over ±2 µm round to 61 pm and add their noise to the limit; ±0.9 µm clips the 1 µm drive.

    The limit of the run holds the ADC (16 bits: 2.5e-14 m/√Hz beside 1e-14: 1.03 → 2.8 °/√h); a full
    scale below the amplitude clips every period near the drive's peaks, counted in 'position_clipped', never silent.
    """
    cfg = measured(1e-14, horizon=20.0, **{"readout.bits": 16})
    assert cfg.readout is not None and cfg.readout.lsb(cfg.physical) == pytest.approx(4.0 / 2**16, rel=1e-12)
    assert run_arw_limit(cfg) > 2.5 * readout_arw_limit(cfg, 1e-14)
    _, _, members = rate_output([cfg])
    assert members.metric("position_clipped")[0] == 0
    clipping = measured(1e-14, horizon=20.0, **{"readout.bits": 16, "readout.full_scale": 0.9e-6})
    _, _, members = rate_output([clipping])
    assert 0 < members.metric("position_clipped")[0] < clipping.steps
    from gyro_sim.tools.simulate import main as gyro_simulate

    params = tmp_path / "clip.yaml"
    params.write_text("/**:\n  ros__parameters:\n    noise.temperature: 300.0\n    estimator.method: kalman\n"
                      "    readout.position_noise: 1.0e-14\n    readout.bits: 16\n    readout.full_scale: 9.0e-7\n")
    assert gyro_simulate([str(ABC), str(params), "--horizon", "20", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"position ADC: {int(members.metric('position_clipped')[0])} of 20000 periods clipped" in err, err


def test_readout_off_is_the_exact_state_and_the_filter_needs_a_pick_off():
    """The filter without a pick-off, a pick-off without the filter, the dull law behind one: one line each."""
    with pytest.raises(ParameterError, match="do not go together"):
        LoopConfig.from_files(ABC, overrides={"estimator.method": "kalman"})
    with pytest.raises(ParameterError, match="do not go together"):
        LoopConfig.from_files(ABC, overrides={"readout.position_noise": 1e-14})
    with pytest.raises(ParameterError, match="not adaptive"):
        LoopConfig.from_files(ABC, overrides={**MEASURED, "readout.position_noise": 1e-14, "law": "dull"})
    assert LoopConfig.from_files(ABC).readout is None
    with pytest.raises(ParameterError, match="'readout.delay_flicker' = 1e-11, 'readout.delay_error' = 0 delay a "
                                             "pick-off, and there is none"):
        LoopConfig.from_files(ABC, overrides={"readout.delay_flicker": 1e-11})
    # a pick-off preset with ftr.yaml, either way round: each line names the overlay that runs it
    preset = ABC.parent / "gyros" / "good_front_end.yaml"
    with pytest.raises(ParameterError, match="the demodulator reads the exact state.*config/ftr_pickoff.yaml"):
        LoopConfig.from_files(ABC, preset, ABC.parent / "ftr.yaml")
    with pytest.raises(ParameterError, match="corrects the estimates.*good_front_end.yaml config/ftr_pickoff.yaml"):
        LoopConfig.from_files(ABC, ABC.parent / "ftr.yaml", preset)
    assert LoopConfig.from_files(ABC, preset, FTR_PICKOFF).law.name == "ftr"
    with pytest.raises(ParameterError, match="'kalman.matched_modes' = true sets the Kalman filter's prior"):
        LoopConfig.from_files(ABC, overrides={"kalman.matched_modes": True})  # least squares: it cannot act


def ftr_measured(position_noise, **overrides):
    return LoopConfig.from_files(ABC, FTR_PICKOFF, overrides={"noise.temperature": 300.0,
                                                              "readout.position_noise": position_noise, **overrides})


@pytest.mark.parametrize("position_noise", [1e-14, 1e-13])
def test_ftr_behind_a_pick_off_reads_the_filters_rate_with_a_calibrated_1sigma(position_noise):
    """Law ftr on the filter's q̂, q̇̂: RMS of (Ω̂ − Ω − ZRO)/1σ within 0.85–1.15 over 8 seeds, 0.4 … 1 s.

    The zero-rate output ZRO = (D_xy − D0_xy)/2 is the demodulator's: the filter holds the nominal D̂_xy (with
    the drive on x alone D_xy and Ω_z are one coefficient). The filter's other entries settle first: the mean
    error was −8e-4 rad/s (1.8σ) over 10–25 ms at 1e-14, −3e-5 (0.1σ) over 0.4–1 s; measured RMS z 1.01 and
    0.94 there. The 1σ is that of the bound N through the pick-off with the filter's memory: set on the nominal
    plant's information I_0, it is T·√(I_0/I), so 1σ = N/√(2T)·(I/I_0)^¼ (0.90 at 1e-14, 1.19 at 1e-13: there
    the drive at the true resonance meets the nominal sense axis' readout noise), within 10 %.
    """
    cfgs = [ftr_measured(position_noise, horizon=1000.0, **{"disturbance.seed": seed}) for seed in range(8)]
    rate, sd, members = rate_output(cfgs)
    cfg = cfgs[0]
    zero_rate_output = (cfg.plant.damping[0, 1] - cfg.nominal.damping[0, 1]) / 2.0 * cfg.physical.omega0
    z = (rate[:, 400:] - 10.0 - zero_rate_output) / sd[:, 400:]
    assert 0.85 < float(np.sqrt(np.mean(z**2))) < 1.15, np.sqrt(np.mean(z**2, axis=1))
    assert (members.metric("diverged_at") < 0).all() and (members.metric("position_clipped") == 0).all()
    assert (members.final_theta[:, 1] == cfg.nominal.damping[0, 1]).all()  # D̂_xy: the nominal, exactly
    r = readout_psd(cfg.readout.asd(cfg.physical, cfg.dt), cfg.physical)
    memory = (fisher_rate(drive_lines(*drive(cfg)), cfg.thermal.psd, cfg.plant, r)
              / fisher_rate(drive_lines(*drive(cfg, cfg.nominal)), cfg.thermal.psd, cfg.nominal, r))
    expected = readout_arw_limit(cfg, position_noise) / np.sqrt(2 * 0.01) * memory**0.25
    assert float(np.median(sd[:, 400:])) == pytest.approx(expected, rel=0.1)


@pytest.mark.slow
@pytest.mark.parametrize(("files", "limit", "matched"), [
    (("gyros/good_front_end.yaml", "ftr_pickoff.yaml"), 0.170, False), (("gyros/mode_matched.yaml",), 0.0858, True)])
def test_the_arw_of_ftr_through_a_pick_off_is_at_its_limit(files, limit, matched):
    """10 s at 300 K: law ftr's ARW within 0.85–1.2 × its limit through the pick-off (targets of issue 33).

    good_front_end (1e-14 m/√Hz, 20 bits): 0.170 °/√h (perfect sensors 0.0857), measured 0.171 (0.99 ×). The
    mode-matched device with its quadrature trimmed behind 1e-13 m/√Hz: 0.0858, within 1.2 × its thermal
    limit 0.0857 as well; measured 0.086 (1.00 ×).
    """
    from gyro_sim.tools.characterize import ALLAN_IMU_RATE
    from gyro_sim.tools.figures_of_merit import output_allan

    cfg = LoopConfig.from_files(ABC, *(ABC.parent / f for f in files),
                                overrides={"horizon": 10_000.0, "imu.rate": ALLAN_IMU_RATE})
    rate, _, members = rate_output([cfg], cfg.imu_periods)
    assert run_arw_limit(cfg) * DEG_PER_ROOT_HOUR == pytest.approx(limit, rel=5e-3)
    arw = output_allan(rate[0], ALLAN_IMU_RATE, cfg).arw_deg_sqrt_h
    assert 0.85 <= arw / limit <= 1.2, arw
    if matched:
        assert arw <= 1.2 * thermal_arw_limit(cfg) * DEG_PER_ROOT_HOUR, arw
    assert members.metric("position_clipped")[0] == 0


@pytest.mark.ros
def test_an_estimator_node_that_does_not_match_the_pick_off_refuses_to_start(prefix, abc_yaml):
    """Behind a pick-off the estimator is the Kalman filter, and the filter needs one: exit 2, one line each."""
    from helpers import finish, start_node

    (filter_only, filter_err), (state_only, state_err) = finish([
        start_node(prefix, "estimator_node", [abc_yaml], ros_args=["-p", "estimator.method:=kalman"]),
        start_node(prefix, "estimator_node", [abc_yaml], ros_args=["-p", "readout.position_noise:=1.0e-14"])])
    assert filter_only == 2 and "'estimator.method' = 'kalman' with no pick-off" in filter_err, filter_err
    assert state_only == 2 and "'estimator.method' = 'gradient' with pick-off" in state_err, state_err


@pytest.mark.slow
def test_the_filter_follows_the_drift_it_knows():
    """FTR behind the good pick-off at rest, 30 s with 0.1 K of drift: ARW within 0.85–1.2 × its limit.

    The drift moves K_xx, K_yy and K_xy; the filter's walks on them (``drift_walks``) follow it. Without
    them its constant K̂ read 0.259 °/√h (0.66 × efficient; 1.04 with, 0.163) on these draws.
    """
    from gyro_sim.loop.kalman import drift_walks
    from gyro_sim.tools.characterize import ALLAN_IMU_RATE
    from gyro_sim.tools.figures_of_merit import output_allan

    cfg = LoopConfig.from_files(ABC, ABC.parent / "gyros" / "good_front_end.yaml", FTR_PICKOFF, overrides={
        "horizon": 30_000.0, "imu.rate": ALLAN_IMU_RATE, "physical.omega_z": 0.0, "drift.temperature_std": 0.1,
        "disturbance.seed": 1})
    walks = drift_walks(cfg)
    assert walks[3] > 0.0 and walks[4] > 0.0 and walks[5] > 0.0 and walks[1] == 0.0  # D_xy: ftr holds it
    rate, _, _ = rate_output([cfg], cfg.imu_periods)
    arw = output_allan(rate[0], ALLAN_IMU_RATE, cfg).arw_deg_sqrt_h
    limit = run_arw_limit(cfg) * DEG_PER_ROOT_HOUR
    assert 0.85 <= arw / limit <= 1.2, (arw, limit)
    assert not drift_walks(LoopConfig.from_files(ABC)).any()  # no drift: constants, today's filter bit for bit


@pytest.mark.slow
def test_a_matched_device_at_rest_reaches_its_limit_when_the_filter_knows_it_is_matched():
    """mode_matched at Ω_z = 0, seeds 0 and 1, 10 s: with kalman.matched_modes ARW ≤ 1.2 × the limit 0.0857.

    Without it FTR, which holds y at zero, leaves K_yy unidentified at rest (its K̂_yy 5.3 and 4.5 % off on these
    seeds) and the matched device reads 0.157 and 0.172 °/√h: > 1.5 × the limit, asserted too. Measured with it:
    0.081, 0.087 (six seeds 0.074–0.091).
    """
    from gyro_sim.tools.figures_of_merit import output_allan

    preset = ABC.parent / "gyros" / "mode_matched.yaml"
    for matched in (True, False):
        cfgs = [LoopConfig.from_files(ABC, preset, overrides={"horizon": 10_000.0, "physical.omega_z": 0.0,
                                                              "disturbance.seed": seed,
                                                              "kalman.matched_modes": matched}) for seed in (0, 1)]
        rate, _, _ = rate_output(cfgs)
        limit = run_arw_limit(cfgs[0]) * DEG_PER_ROOT_HOUR
        ratios = [output_allan(r, 1000.0, c).arw_deg_sqrt_h / limit for r, c in zip(rate, cfgs, strict=True)]
        assert all(0.85 <= x <= 1.2 for x in ratios) if matched else all(x > 1.5 for x in ratios), (matched, ratios)


@pytest.mark.parametrize("preset", ["commercial_front_end", "good_front_end", "mode_matched"])
def test_each_front_end_preset_states_its_limit_and_runs(preset):
    """config/gyros/<preset>.yaml on config/abc.yaml: the limit its header states (3 digits), and 20 ms run.

    The rate output at the end within 5 of its stated 1σ of the true 10 rad/s (law ftr's: plus its zero-rate
    output (D_xy − D0_xy)/2).
    """
    import re

    from gyro_sim.loop.simulate import simulate

    path = ABC.parent / "gyros" / f"{preset}.yaml"
    stated = float(re.findall(r"limit[^:]*?:? ([0-9.]+) deg/sqrt\(h\)", path.read_text())[-1])
    cfg = LoopConfig.from_files(ABC, path, overrides={"horizon": 20.0})
    assert cfg.readout is not None and cfg.estimator_method == "kalman"
    assert run_arw_limit(cfg) * DEG_PER_ROOT_HOUR == pytest.approx(stated, rel=5e-3)
    run = simulate(cfg)
    rate, sd = run.rate_output[-1] * cfg.physical.omega0
    zero_rate_output = (cfg.plant.damping[0, 1] - cfg.nominal.damping[0, 1]) / 2.0 * cfg.physical.omega0
    expected = 10.0 + (zero_rate_output if cfg.law.name == "ftr" else 0.0)
    assert abs(rate - expected) < 5.0 * sd and 0.0 < sd < 0.1, (rate, sd)
    if preset == "mode_matched":  # K_xy = 0 has no relative error: the largest is over K_xx, K_yy (was NaN)
        from gyro_sim.loop.batch import simulate_batch

        k_error = simulate_batch([cfg]).metrics["k_error_max_rel"][0]
        assert 0.0 < k_error < 0.5, k_error


def test_an_uncalibrated_delay_mismatch_biases_the_rate_and_a_known_delay_does_not():
    """1 ns more delay on y than on x: Ω̂ off by −K_xy·Δ/4 (READOUT.md's estimate, 0.0213 rad/s, 4,400 °/h).

    2 seeds × 0.2 s at 1e-14 m/√Hz, the same draws with and without: the mean error within 5 % of it
    (measured −0.02137 against −0.02129 over 4 × 0.4 s), 11× the 1σ the filter states; the sign follows
    the mismatch's. A common delay of 100 ns, which the filter knows and undoes, moves the mean by < 0.05
    of the 1σ.
    """
    def mean_error(**extra):
        cfgs = [measured(1e-14, horizon=300.0, **{"disturbance.seed": seed}, **extra) for seed in range(2)]
        rate, sd, _ = rate_output(cfgs)
        return float(np.mean(rate[:, 100:]) - 10.0), float(np.mean(sd[:, 100:]))

    cfg = measured(1e-14)
    expected = cfg.plant.stiffness[0, 1] * (1e-9 * cfg.physical.omega0) / 4.0 * cfg.physical.omega0  # [rad/s]
    assert expected == pytest.approx(0.0213, rel=0.01)
    base, sd = mean_error()
    known, _ = mean_error(**{"readout.delay": 1e-7})
    assert abs(known - base) < 0.05 * sd
    late, _ = mean_error(**{"readout.delay_mismatch": 1e-9})
    early, _ = mean_error(**{"readout.delay": 1e-7, "readout.delay_mismatch": -1e-9})
    assert late - base == pytest.approx(-expected, rel=0.05) and early - base == pytest.approx(expected, rel=0.05)
    with pytest.raises(ParameterError, match="one control period"):
        measured(1e-14, **{"readout.delay_mismatch": -1e-9})
    with pytest.raises(ParameterError, match="and there is none"):
        LoopConfig.from_files(ABC, overrides={"readout.delay": 1e-9})


def test_an_uncalibrated_common_delay_leaks_ftrs_quadrature_into_its_rate_and_barely_moves_abc():
    """The filter undoes 1 ns less (more) of the common delay than there is: FTR's rate off by ∓K_xy·δτ/2.

    Both axes are then read 1 ns late against the drive, whose phase turns the quadrature (K_xy x, held by law
    ftr: 2,062 rad/s of rate-equivalent, READOUT.md) into the rate by ω·δτ: K_xy·δτ/2 = 0.0426 rad/s = 8,784 °/h
    (READOUT.md: ~8,800). Measured −0.04258 / +0.04259 rad/s over 2 seeds × 0.4 s, 1e-14 m/√Hz, the same draws
    with and without. ABC's filter identifies K_xy from both axes' drive: +1.9e-4 / −4.1e-5 rad/s, < 0.1 of its 1σ.
    """
    def mean_error(files, **extra):
        cfgs = [LoopConfig.from_files(*files, overrides={"horizon": 400.0, "disturbance.seed": seed, **extra})
                for seed in range(2)]
        rate, sd, _ = rate_output(cfgs)
        return float(np.mean(rate[:, 100:])), float(np.mean(sd[:, 100:]))

    good = ABC.parent / "gyros" / "good_front_end.yaml"
    ftr = [ABC, good, FTR_PICKOFF]
    cfg = LoopConfig.from_files(*ftr)
    leak = cfg.plant.stiffness[0, 1] * (1e-9 * cfg.physical.omega0) / 2.0 * cfg.physical.omega0  # [rad/s]
    assert leak == pytest.approx(0.0426, rel=0.01)
    base, _ = mean_error(ftr)
    late, _ = mean_error(ftr, **{"readout.delay_error": 1e-9})
    early, _ = mean_error(ftr, **{"readout.delay_error": -1e-9})
    assert late - base == pytest.approx(-leak, rel=0.02) and early - base == pytest.approx(leak, rel=0.02)
    abc_base, abc_sd = mean_error([ABC, good])
    abc_late, _ = mean_error([ABC, good], **{"readout.delay_error": 1e-9})
    assert abs(abc_late - abc_base) < 0.2 * abc_sd < 0.01 * leak
    with pytest.raises(ParameterError, match="and there is none"):
        LoopConfig.from_files(ABC, overrides={"readout.delay_error": 1e-9})
    with pytest.raises(ParameterError, match=r"make the filter undo 2e-06 s; allowed: within ± one control period"):
        LoopConfig.from_files(*ftr, overrides={"readout.delay_error": 2e-6})


def test_the_drive_noise_sets_the_limit_the_filter_reaches():
    """A drive voltage noise of 1e-8/√Hz: ABC's limit 0.221 → 0.786 °/√h on the exact state.

    Its ~51/79 µN rms drive force makes 7–17× the thermal force PSD; FTR's resonant drive 0.0857 → 0.0993.

    Behind the good pick-off (1e-14) with it, the filter (told the noise's level, not its draws) keeps an
    honest 1σ: RMS (Ω̂ − Ω)/1σ within 0.85–1.15 over 8 seeds × 100 ms; its limit 1.29 °/√h (gyro_simulate
    over 5 s with a 20-bit ADC: 1.39 against 1.30; least squares on the exact state: 0.898 against 0.786).
    """
    exact = LoopConfig.from_files(ABC, overrides={"noise.temperature": 300.0, "actuator.noise": 1e-8})
    assert run_arw_limit(exact) * DEG_PER_ROOT_HOUR == pytest.approx(0.786, rel=2e-3)
    ftr = LoopConfig.from_files(ABC, ABC.parent / "ftr.yaml",
                                overrides={"noise.temperature": 300.0, "actuator.noise": 1e-8})
    assert run_arw_limit(ftr) * DEG_PER_ROOT_HOUR == pytest.approx(0.0993, rel=2e-3)
    cfgs = [measured(1e-14, horizon=100.0, **{"actuator.noise": 1e-8, "disturbance.seed": s}) for s in range(8)]
    assert run_arw_limit(cfgs[0]) * DEG_PER_ROOT_HOUR == pytest.approx(1.29, rel=5e-3)
    rate, sd, _ = rate_output(cfgs)
    z = (rate[:, 10:] - 10.0) / sd[:, 10:]
    assert 0.85 < float(np.sqrt(np.mean(z**2))) < 1.15, np.sqrt(np.mean(z**2, axis=1))


def test_a_dac_rounds_the_force_the_loop_knows_and_counts_what_it_clips():
    """16 bits over ±5 mN: the recorded force is on the LSB's grid; ±0.5 mN clips, counted in 'force_clipped'.

    The loop knows what it wrote, so the rounding adds no noise to the limit (none without noise); ±0.5 mN
    clips the start-up's 1.4 mN peaks.
    """
    from gyro_sim.loop.simulate import simulate

    cfg = LoopConfig.from_files(ABC, overrides={"horizon": 20.0, "actuator.bits": 16})
    assert cfg.actuator is not None and run_arw_limit(cfg) is None  # no noise: no limit
    lsb = cfg.actuator.lsb(cfg.physical)
    run = simulate(cfg)
    assert np.array_equal(np.round(run.control / lsb) * lsb, run.control)
    members = Members([LoopConfig.from_files(ABC, overrides={"horizon": 20.0, "actuator.bits": 16,
                                                              "actuator.full_scale": 5e-4})])
    members.run()
    assert 0 < members.metric("force_clipped")[0] < members.steps
    assert Members([cfg]).metric("force_clipped")[0] == 0


@pytest.mark.ros
def test_the_graphs_plant_takes_the_dacs_codes_only_and_multiplies_them_by_the_drive_noise():
    """The controller writes the DAC's codes (as the compiled loop does); the plant refuses a force off its grid."""
    from gyro_sim.loop.controller import Controller
    from gyro_sim.plant_node import ActuatorSide

    cfg = LoopConfig.from_files(ABC, overrides={"actuator.bits": 16, "actuator.noise": 1e-8})
    assert cfg.actuator is not None
    lsb, sigma = cfg.actuator.lsb(cfg.physical), cfg.actuator.sigma(cfg.physical, cfg.dt)
    u = Controller(cfg).control(0, cfg.initial_state.copy(), np.array(to_vector(cfg.initial_estimate)))
    assert np.array_equal(np.round(u / lsb) * lsb, u) and np.abs(u).max() > 100 * lsb
    force = ActuatorSide(cfg).force(0, u)
    assert 0 < np.abs(force / u - 1.0).max() < 6 * sigma  # F = u (1 + n): n of σ a period
    with pytest.raises(ValueError, match="not a code of the"):
        ActuatorSide(cfg).force(0, u + 0.3 * lsb)


@pytest.mark.parametrize(("name", "value", "why"), [
    *((name, value, why) for name in ("readout.position_noise", "readout.full_scale", "readout.delay",
                                      "readout.delay_mismatch", "readout.delay_flicker", "readout.delay_error",
                                      "actuator.full_scale",
                                      "actuator.noise", "drift.thermal_time")
      for value, why in ((".nan", "is not finite"), ("1.0e+300", "is out of range"), ("-1.0", "is out of range"))),
    ("readout.delay_flicker", "1.0e-300", "allowed: 0 (off) or >= 1e-18"),
    *(("kalman.matched_modes", value, "is not a bool") for value in ("'yes'", "1", "[true]", "null")),
    ("readout.full_scale", "5.0e-324", "is out of range"),  # an LSB of 0: the ADC silently off
    ("actuator.full_scale", "5.0e-324", "is out of range"),
    *((name, value, why) for name in ("readout.bits", "actuator.bits")
      for value, why in (("-1", "is out of range"), ("33", "is out of range"),
                         ("100000000000000000000000", "is not a 64-bit integer"))),
    ("kalman.prior_stddev", "[.nan, 0.5, 0.1, 100.0]", "is not finite"),
    ("kalman.prior_stddev", "[1.0e+300, 0.5, 0.1, 100.0]", "is out of range"),  # its square is inf: it ran
    ("kalman.prior_stddev", "[-0.5, 0.5, 0.1, 100.0]", "is out of range"),
])
def test_a_bad_electronics_value_is_one_line_and_exit_2_and_writes_nothing(tmp_path, capsys, name, value, why):
    """Each new parameter given NaN, 1e300, a negative or an out-of-range integer: one line, exit 2, nothing written.

    With --force on an existing --rate-out and a --bag to write: the file as it was, no bag.
    """
    from gyro_sim.tools.simulate import main as gyro_simulate

    params = tmp_path / "bad.yaml"
    params.write_text("/**:\n  ros__parameters:\n    noise.temperature: 300.0\n    estimator.method: kalman\n"
                      f"    readout.position_noise: 1.0e-14\n    drift.temperature_std: 0.1\n    {name}: {value}\n")
    rate = tmp_path / "rate.csv"
    rate.write_text("t_s,omega_hat_rad_s\n")
    code = gyro_simulate([str(ABC), str(params), "--horizon", "2", "--rate-out", str(rate), "--force",
                          "--bag", str(tmp_path / "bag")])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert f"parameter '{name}' = " in lines[0] and why in lines[0], lines[0]
    assert rate.read_text() == "t_s,omega_hat_rad_s\n" and not (tmp_path / "bag").exists()
