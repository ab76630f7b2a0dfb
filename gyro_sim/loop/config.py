"""Typed run configuration built from the validated parameters."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from gyro_controller.ftr import FtrGains
from gyro_controller.laws import CONTROL_LAWS, ControlGains, ControlLaw, LawCode
from gyro_estimator.estimators import ESTIMATORS, Estimator
from gyro_estimator.least_squares import LeastSquaresSettings
from gyro_sim.core.actuator import Actuator
from gyro_sim.core.adaptation import AdaptationGains
from gyro_sim.core.disturbance import DisturbanceSpec
from gyro_sim.core.drift import DRIFT_PERIODS, DriftSpec, DriftTable
from gyro_sim.core.model import (
    VARIATION_ENTRIES,
    PhysicalParameters,
    PlantParameters,
    Vector,
    nondimensionalize,
    with_variation,
)
from gyro_sim.core.parameters import ParameterError, Value, as_bool, as_float, as_floats, as_int, as_str
from gyro_sim.core.rate_profile import RateProfile, RateTable, rate_sequence
from gyro_sim.core.readout import PickOff
from gyro_sim.core.reference import Reference
from gyro_sim.core.thermal import ThermalNoise
from gyro_sim.loop.schema import SCHEMA


def _whole(ratio: float, name: str, value: float, unit: str) -> int:
    """``ratio`` as a whole number >= 1, or a ParameterError naming ``name``."""
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, abs(ratio)):
        raise ParameterError(f"parameter '{name}' = {value!r} is not a whole number of {unit} "
                             f"(ratio {ratio:.9g}); allowed: a whole multiple >= 1 of {unit}")
    return n


def _imu_periods(imu_rate: float, control_rate: float) -> int:
    """Control periods per 'imu' message (0 = off), or a ParameterError if the rates do not divide."""
    if imu_rate == 0.0:
        return 0
    ratio = control_rate / imu_rate
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * ratio:
        near = control_rate / max(n, 1)
        raise ParameterError(f"parameter 'imu.rate' = {imu_rate:g} Hz does not divide the control rate "
                             f"omega0/dt = {control_rate:g} Hz (ratio {ratio:.9g}); allowed: the control rate over a "
                             f"whole number >= 1, e.g. {near:g}")
    return n


@dataclass(frozen=True)
class LoopConfig:
    """Everything one closed-loop run needs, non-dimensional unless stated.

    Attributes:
        dt: Control period h.
        steps: Number of control periods N = horizon/dt.
        dt_ns: Control period in physical time [ns]: dt/ω0 (1 µs for the paper's dt = 0.001 and
            ω0 = 1000 rad/s). Stamps and /clock are t_k = k·dt_ns, so ROS tools read true rates.
        reference: Reference trajectory q_d.
        physical: Physical parameters (SI).
        nominal: Nominal plant D0, K0, Ω0 (from ``physical``).
        plant: True plant (nominal with the variations).
        initial_state: [x, y, ẋ, ẏ] at t = 0.
        substeps: RK4 steps per control period.
        disturbance: External disturbance.
        thermal: Thermomechanical noise of the true plant, or None (``noise.temperature`` = 0).
        drift: The temperature drift of the true plant, or None (``drift.temperature_std`` = 0).
        readout: The pick-off the loop reads the position through, or None (the loop reads the exact state).
        actuator: The DAC and drive noise the force goes through, or None (the mass gets the exact force).
        law: Control law.
        control_gains: c1, c2, ρ, boundary layer.
        adaptation_gains: γ_D, γ_K, γ_Ω.
        initial_estimate: D̂(0), K̂(0), Ω̂_z(0).
        estimator_method: ``estimator.method`` (a key of ``ESTIMATORS``).
        least_squares: Settings of the least-squares estimator.
        correction_gains: γ of the controller's correction δ to the estimates, or None (off).
        drive: Gains of the force-to-rebalance loop (``law`` ftr).
        rate: The true rate's time course Ω_z(t).
        imu_periods: Control periods per 'imu' message (``imu.rate``; 0 = off).
        values: The validated parameter values this was built from.
    """

    dt: float
    steps: int
    dt_ns: int
    reference: Reference
    physical: PhysicalParameters
    nominal: PlantParameters
    plant: PlantParameters
    initial_state: Vector
    substeps: int
    disturbance: DisturbanceSpec
    thermal: ThermalNoise | None
    drift: DriftSpec | None
    readout: PickOff | None
    actuator: Actuator | None
    law: ControlLaw
    control_gains: ControlGains
    adaptation_gains: AdaptationGains
    initial_estimate: PlantParameters
    estimator_method: str
    least_squares: LeastSquaresSettings
    correction_gains: AdaptationGains | None
    drive: FtrGains
    rate: RateProfile
    imu_periods: int
    values: Mapping[str, Value]

    @classmethod
    def from_values(cls, v: Mapping[str, Value], whole: bool = True) -> LoopConfig:
        """Build from validated values (``SCHEMA.resolve``, ``SCHEMA.load_files`` or a node's).

        ``whole``: the values are the run's, so that parameters of different nodes can be checked
        together; a node's (False) hold the defaults of the other nodes' groups.
        """
        def f(name: str) -> float:
            return as_float(v[name])

        def floats(name: str) -> list[float]:
            return as_floats(v[name])

        dt = f("dt")
        steps = _whole(f("horizon") / dt, "horizon", f("horizon"), f"dt = {dt:g}")
        dt_ns = _whole(dt / f("physical.omega0") * 1e9, "dt", dt, f"nanoseconds of physical time (dt/omega0 "
                       f"with omega0 = {f('physical.omega0'):g} rad/s)")
        sample_time = f("disturbance.sample_time") or dt
        sample_steps = _whole(sample_time / dt, "disturbance.sample_time", sample_time, f"dt = {dt:g}")
        physical = PhysicalParameters(**{p.name: f(f"physical.{p.name}") for p in fields(PhysicalParameters)})
        nominal = nondimensionalize(physical)
        plant = with_variation(nominal, f("variation.spring"), f("variation.damping"), f("variation.coupling"),
                               {name: f(f"variation.{name}") for name in VARIATION_ENTRIES})
        for group, name in (("spring", "k_xx"), ("spring", "k_yy"), ("damping", "d_xx"), ("damping", "d_yy")):
            total = f(f"variation.{group}") + f(f"variation.{name}")
            if total < -0.9:
                raise ParameterError(f"parameters 'variation.{group}' + 'variation.{name}' = {total:g} leave {name} "
                                     f"at {100 * (1 + total):.0f} % of the nominal; allowed: a sum >= -0.9")
        scale = f("initial_estimate.scale")
        step = floats("disturbance.step_amplitude")
        prior = floats("estimator.prior_stddev")
        sweep = floats("rate.sweep")
        law = CONTROL_LAWS[as_str(v["law"])]
        correction = floats("correction.gamma")
        if any(correction) and (not law.adaptive or not law.corrects):
            raise ParameterError(f"parameter 'correction.gamma' = {correction} corrects the estimates, which "
                                 f"law '{law.name}' does not use; allowed: [0.0, 0.0, 0.0] with this law (a device "
                                 "preset of config/gyros/ sets its loop's: give the law's overlay after it, e.g. "
                                 "config/gyros/paper_300k.yaml config/ftr.yaml; behind a pick-off "
                                 "config/gyros/good_front_end.yaml config/ftr_pickoff.yaml)")
        method = as_str(v["estimator.method"])
        if whole and law.adaptive and method != "kalman" and (law.code == LawCode.FTR) != (method == "demodulator"):
            raise ParameterError(f"parameters 'law' = '{law.name}' and 'estimator.method' = '{method}' do not go "
                                 "together: the demodulator reads the rate of law 'ftr', and only it does")
        readout = (PickOff(f("readout.position_noise"), as_int(v["readout.bits"]), f("readout.full_scale"),
                           as_int(v["disturbance.seed"]), f("readout.delay"), f("readout.delay_mismatch"),
                           f("readout.delay_flicker"), f("readout.delay_error"))
                   if f("readout.position_noise") > 0.0 or as_int(v["readout.bits"]) > 0 else None)
        delays = (f("readout.delay"), f("readout.delay") + f("readout.delay_mismatch"))
        if readout is None and (any(delays) or f("readout.delay_flicker") or f("readout.delay_error")):
            raise ParameterError(f"parameters 'readout.delay' = {delays[0]:g}, 'readout.delay_mismatch' = "
                                 f"{delays[1] - delays[0]:g}, 'readout.delay_flicker' = "
                                 f"{f('readout.delay_flicker'):g}, 'readout.delay_error' = "
                                 f"{f('readout.delay_error'):g} delay a pick-off, and there is none; allowed: 0 with "
                                 "readout.position_noise = 0 and readout.bits = 0")
        period_s = dt / f("physical.omega0")
        if min(delays) < 0.0 or max(delays) > period_s:
            raise ParameterError(f"parameters 'readout.delay' = {delays[0]:g} s and 'readout.delay_mismatch' = "
                                 f"{delays[1] - delays[0]:g} s give y a delay of {delays[1]:g} s; allowed: both delays "
                                 f"within 0 … one control period ({period_s:g} s)")
        undone = f("readout.delay") + f("readout.delay_error")
        if not abs(undone) <= period_s:  # a calibration may err below zero
            raise ParameterError(f"parameters 'readout.delay' = {delays[0]:g} s and 'readout.delay_error' = "
                                 f"{f('readout.delay_error'):g} s make the filter undo {undone:g} s; allowed: within "
                                 f"± one control period ({period_s:g} s)")
        if whole and readout is not None and law.code == LawCode.FTR and method == "demodulator":
            raise ParameterError(
                f"parameters 'readout.position_noise' = {f('readout.position_noise'):g}, 'readout.bits' = "
                f"{as_int(v['readout.bits'])} and 'estimator.method' = 'demodulator' do not go together: the "
                "demodulator reads the exact state; behind a pick-off law ftr reads the Kalman filter's q^, dq^ and "
                "rate: give config/ftr_pickoff.yaml after the preset (config/abc.yaml "
                "config/gyros/good_front_end.yaml config/ftr_pickoff.yaml)")
        if whole and (readout is not None) != (method == "kalman"):
            raise ParameterError(
                f"parameters 'readout.position_noise' = {f('readout.position_noise'):g}, 'readout.bits' = "
                f"{as_int(v['readout.bits'])} and 'estimator.method' = '{method}' do not go together: behind a "
                "pick-off the loop sees the measured position only and estimator 'kalman' gives the law q^, dq^; "
                "the Kalman filter needs a pick-off (readout.position_noise > 0 or readout.bits > 0)")
        if whole and as_bool(v["kalman.matched_modes"]) and method != "kalman":
            raise ParameterError(f"parameter 'kalman.matched_modes' = true sets the Kalman filter's prior, and "
                                 f"'estimator.method' = '{method}' is not the filter; allowed: false with it")
        if whole and readout is not None and not law.adaptive:
            raise ParameterError(f"parameter 'readout.position_noise': law '{law.name}' is not adaptive; behind a "
                                 "pick-off the law reads the Kalman filter's states (an adaptive law: abc, park, "
                                 "or ftr)")
        return cls(
            dt=dt,
            steps=steps,
            dt_ns=dt_ns,
            reference=Reference(*(np.array(floats(f"reference.{p}")) for p in ("amplitude", "frequency", "phase"))),
            physical=physical,
            nominal=nominal,
            plant=plant,
            initial_state=np.array(floats("initial.position") + floats("initial.velocity")),
            substeps=as_int(v["substeps"]),
            disturbance=DisturbanceSpec(f("disturbance.noise_std"), sample_steps, as_int(v["disturbance.seed"]),
                                        (step[0], step[1]), f("disturbance.step_time")),
            thermal=(ThermalNoise.of(plant, physical, f("noise.temperature"), dt, as_int(v["disturbance.seed"]))
                     if f("noise.temperature") > 0.0 else None),
            drift=(DriftSpec(f("drift.temperature_std"), f("drift.time_constant"),
                             (floats("drift.coefficients")[0], floats("drift.coefficients")[1],
                              floats("drift.coefficients")[2]),
                             DRIFT_PERIODS * dt / physical.omega0, as_int(v["disturbance.seed"]),
                             f("drift.thermal_time"))
                   if f("drift.temperature_std") > 0.0 else None),
            readout=readout,
            actuator=(Actuator(as_int(v["actuator.bits"]), f("actuator.full_scale"), f("actuator.noise"),
                               as_int(v["disturbance.seed"]))
                      if as_int(v["actuator.bits"]) > 0 or f("actuator.noise") > 0.0 else None),
            law=law,
            control_gains=ControlGains(np.array(floats("gains.c1")).reshape(2, 2),
                                       np.array(floats("gains.c2")).reshape(2, 2),
                                       f("robust.rho"), f("robust.boundary_layer")),
            correction_gains=AdaptationGains(*correction) if any(correction) else None,
            drive=FtrGains(f("ftr.amplitude") / physical.q0, f("ftr.pll_bandwidth"), f("ftr.agc_bandwidth"),
                           f("ftr.rebalance_bandwidth"), f("ftr.quadrature_bandwidth"), f("ftr.sense_stiffness"),
                           f("ftr.sense_damping"), nominal),
            rate=RateProfile.physical(as_str(v["rate.profile"]), physical.omega0, physical.omega_z,
                                      f("rate.amplitude"), f("rate.start"), f("rate.slope"), f("rate.frequency"),
                                      f("rate.phase"), (sweep[0], sweep[1]),
                                      steps * dt, dt),
            adaptation_gains=AdaptationGains(f("adaptation.gamma_d"), f("adaptation.gamma_k"),
                                             f("adaptation.gamma_omega")),
            initial_estimate=PlantParameters(scale * nominal.damping, scale * nominal.stiffness,
                                             f("initial_estimate.omega_z")),
            estimator_method=method,
            least_squares=LeastSquaresSettings(
                prior_stddev=(prior[0], prior[1], prior[2], prior[3]),
                prior_periods=round(f("estimator.prior_time") / dt),
                forgetting=f("estimator.forgetting"),
                jump_threshold=f("estimator.jump_threshold"),
                output_periods=f("estimator.output_time") / dt),
            imu_periods=_imu_periods(f("imu.rate"), f("physical.omega0") / dt),
            values=dict(v),
        )

    def true_rates(self) -> Vector | None:
        """Ω_z(t_k) of every period, or None for a constant rate (the plant's Ω_z)."""
        return None if self.rate.kind == "constant" else rate_sequence(self.rate, self.steps, self.dt)

    def drift_table(self) -> DriftTable | None:
        """ΔT(t_k) period by period in O(1) memory, or None without drift."""
        return None if self.drift is None else DriftTable(self.drift)

    def rate_table(self) -> RateTable | None:
        """Ω_z(t_k) period by period in O(1) memory, or None for a constant rate (the plant's Ω_z)."""
        return None if self.rate.kind == "constant" else RateTable(self.rate)

    def make_estimator(self) -> Estimator:
        """A fresh estimator of ``estimator_method`` at θ̂_0 = ``initial_estimate`` (the filter: ``kalman_filter``)."""
        return ESTIMATORS[self.estimator_method].create(self.initial_estimate, self.adaptation_gains,
                                                        self.least_squares, self.dt)

    @classmethod
    def from_files(cls, *paths: str | Path, overrides: Mapping[str, object] | None = None) -> LoopConfig:
        """Load ROS parameter YAML files as the loop's nodes would, then ``overrides``.

        Raises:
            ParameterError: on a bad file, an unknown name or a bad value.
        """
        values = SCHEMA.resolve((overrides or {}).items(), SCHEMA.load_files(*paths))
        return cls.from_values(values)
