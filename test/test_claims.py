"""A claim's verdict and its sentence come from one criterion, whose bound is the run's own."""

import math

from gyro_sim.tools.claims import Claim, Criterion
from gyro_sim.tools.reproduce import seed_claims


def test_one_criterion_gives_the_verdict_and_the_sentence():
    c = Criterion("final |Ω̂ − Ω_z|", 0.4, 0.5, "5 % of the true rate, 10 rad/s", " rad/s")
    assert c.holds
    assert c.sentence() == "final |Ω̂ − Ω_z| 0.4 rad/s; criterion < 0.5 rad/s (5 % of the true rate, 10 rad/s)."
    assert not Criterion("x", 0.6, 0.5, "b").holds and Criterion("x", 0.6, 0.5, "b", below=False).holds
    assert not Criterion("x", math.nan, 0.5, "b").holds and not Criterion("x", math.nan, 0.5, "b", below=False).holds
    claim = Claim.decided("Ω̂ converges.", c, "Ω̂ = 9.6 rad/s.")
    assert claim.verdict == "holds" and claim.evidence == c.sentence() + " Ω̂ = 9.6 rad/s."


def _row(scenario: str, rate: float, error_rms: float, rho: float = 0.0) -> dict:
    return {"scenario": scenario, "estimator": "gradient", "seeds": 3, "omega_true_rad_s": rate,
            "omega_error_rms_rad_s": error_rms, "bound_rad_s": 0.1, "k_error_max": 0.001, "rho": rho,
            "step_time": 20.0, "rms_e1_last_quarter_mean": 1e-3}


def test_the_seed_claims_bound_is_five_percent_of_the_configured_rate():
    """'< 5 % of the rate' is decided by 5 % of each run's own true rate, not by a fixed bound."""
    for rate, error, holds in ((10.0, 0.4, True), (20.0, 0.9, True), (4.0, 0.4, False)):
        [claim] = seed_claims([_row("fig04_abc_noise", rate, error)], step_seen=True)
        assert claim.holds is holds and f"criterion < {0.05 * rate:.3g} rad/s" in claim.evidence, claim


def test_the_step_claims_name_the_configured_rho_and_step_time():
    rows = [_row("fig07_step", 10.0, 0.3), _row("fig08_step_robust", 10.0, 0.2, rho=75.0)]
    claims = seed_claims(rows, step_seen=True)
    assert len(claims) == 2 and all("ρ = 75" in c.evidence or "ρ = 75" in c.text for c in claims)
    assert all("ρ = 150" not in c.evidence for c in claims)
    not_seen = seed_claims(rows, step_seen=False)
    assert [c.holds for c in not_seen] == [None, None] and "before the step at t = 20" in not_seen[0].evidence


def test_the_single_run_step_claim_reads_rho_and_the_step_time_from_the_bag():
    """The branch a full-length study takes (past the step): ρ and t of the step from the run's configuration."""
    from pathlib import Path
    from types import SimpleNamespace

    import numpy as np

    from gyro_sim.loop.config import LoopConfig
    from gyro_sim.tools.reproduce import check_claims

    configs = Path(__file__).resolve().parents[1] / "config"
    cfg = LoopConfig.from_files(configs / "abc.yaml", configs / "scenarios" / "fig08_step_robust.yaml",
                                overrides={"robust.rho": 75.0})
    run = SimpleNamespace(cfg=cfg, trajectory=SimpleNamespace(estimates=np.zeros((cfg.steps, 9)),
                                                              time=np.arange(cfg.steps) * cfg.dt))
    def metrics_of(rms_e1, max_e1, omega):
        estimates = SimpleNamespace(omega_z=SimpleNamespace(estimate_rad_s=omega))
        return SimpleNamespace(after_step=SimpleNamespace(rms_e1=rms_e1, max_e1=max_e1), estimates=estimates,
                               require_estimates=lambda: estimates)

    metrics = {"fig07_step": metrics_of([0.02, 0.01], [0.1, 0.1], -40.0),
               "fig08_step_robust": metrics_of([0.004, 0.003], [0.02, 0.02], 3.0)}
    [claim] = check_claims(metrics, {"fig08_step_robust": run})
    assert claim.holds and f"after t = {cfg.disturbance.step_time:g}: RMS e1 with ρ = 75 0.004" in claim.evidence
    assert "ρ = 150" not in claim.evidence and "criterion < 0.01 (half of the 2.00e-02 without)" in claim.evidence


def test_scenario_labels_take_their_numbers_from_the_run():
    """The report's scenario labels and figure titles read step, step time and ρ from the run (were typed as 150)."""
    from pathlib import Path

    from gyro_sim.loop.config import LoopConfig
    from gyro_sim.tools.claims import with_run_values
    from gyro_sim.tools.reproduce import SCENARIOS

    configs = Path(__file__).resolve().parents[1] / "config"
    robust = next(sc for sc in SCENARIOS if sc.name == "fig08_step_robust")
    files = (configs / "abc.yaml", configs / "scenarios" / "fig08_step_robust.yaml")
    assert with_run_values(robust.label, LoopConfig.from_files(*files)).endswith(
        "step of 100 at t = 20, robust term ρ = 150")
    other = LoopConfig.from_files(*files, overrides={"robust.rho": 42.5, "disturbance.step_time": 7.0})
    assert with_run_values(robust.label, other).endswith("step of 100 at t = 7, robust term ρ = 42.5")
