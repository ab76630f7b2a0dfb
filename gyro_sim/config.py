"""Typed run configuration built from the validated parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from gyro_controller.laws import CONTROL_LAWS, ControlGains, ControlLaw
from gyro_estimator.adaptive import AdaptationGains
from gyro_sim.disturbance import DisturbanceSpec
from gyro_sim.model import PhysicalParameters, PlantParameters, nondimensionalize, with_variation
from gyro_sim.parameters import SPECS, ParameterError, Value, check_value, load_parameters
from gyro_sim.reference import Reference


def _whole(ratio: float, name: str, value: float, unit: str) -> int:
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, abs(ratio)):
        raise ParameterError(f"parameter '{name}' = {value!r} is not a whole number of {unit} "
                             f"(ratio {ratio:.9g}); allowed: a whole multiple >= 1 of {unit}")
    return n


@dataclass(frozen=True)
class LoopConfig:
    """Everything one closed-loop run needs, non-dimensional unless stated.

    Attributes:
        dt: Control period h.
        steps: Number of control periods N = horizon/dt.
        dt_ns: Control period as a sim-clock duration [ns] (1 s of sim clock = one
            non-dimensional time unit).
        reference: Reference trajectory q_d.
        physical: Physical parameters (SI).
        nominal: Nominal plant D0, K0, Ω0 (from ``physical``).
        plant: True plant (nominal with the variations).
        initial_state: [x, y, ẋ, ẏ] at t = 0.
        substeps: RK4 steps per control period.
        disturbance: External disturbance.
        law: Control law.
        control_gains: c1, c2, ρ, boundary layer.
        adaptation_gains: γ_D, γ_K, γ_Ω.
        initial_estimate: D̂(0), K̂(0), Ω̂_z(0).
        values: The validated parameter values this was built from.
    """

    dt: float
    steps: int
    dt_ns: int
    reference: Reference
    physical: PhysicalParameters
    nominal: PlantParameters
    plant: PlantParameters
    initial_state: np.ndarray
    substeps: int
    disturbance: DisturbanceSpec
    law: ControlLaw
    control_gains: ControlGains
    adaptation_gains: AdaptationGains
    initial_estimate: PlantParameters
    values: Mapping[str, Value]

    @classmethod
    def from_values(cls, v: Mapping[str, Value]) -> "LoopConfig":
        """Build from validated values (``parameters.load_parameters`` or a node's)."""
        dt = float(v["dt"])
        steps = _whole(float(v["horizon"]) / dt, "horizon", v["horizon"], f"dt = {dt:g}")
        dt_ns = _whole(dt * 1e9, "dt", dt, "nanoseconds")
        sample_time = float(v["disturbance.sample_time"]) or dt
        sample_steps = _whole(sample_time / dt, "disturbance.sample_time", sample_time, f"dt = {dt:g}")
        physical = PhysicalParameters(**{f: float(v[f"physical.{f}"]) for f in PhysicalParameters.__dataclass_fields__})
        nominal = nondimensionalize(physical)
        plant = with_variation(nominal, float(v["variation.spring"]), float(v["variation.damping"]),
                               float(v["variation.coupling"]))
        scale = float(v["initial_estimate.scale"])
        return cls(
            dt=dt,
            steps=steps,
            dt_ns=dt_ns,
            reference=Reference(*(np.array(v[f"reference.{f}"]) for f in ("amplitude", "frequency", "phase"))),
            physical=physical,
            nominal=nominal,
            plant=plant,
            initial_state=np.array(list(v["initial.position"]) + list(v["initial.velocity"])),
            substeps=int(v["substeps"]),
            disturbance=DisturbanceSpec(float(v["disturbance.noise_std"]), sample_steps,
                                        int(v["disturbance.seed"]), tuple(v["disturbance.step_amplitude"]),
                                        float(v["disturbance.step_time"])),
            law=CONTROL_LAWS[str(v["law"])],
            control_gains=ControlGains(np.array(v["gains.c1"]).reshape(2, 2), np.array(v["gains.c2"]).reshape(2, 2),
                                       float(v["robust.rho"]), float(v["robust.boundary_layer"])),
            adaptation_gains=AdaptationGains(float(v["adaptation.gamma_d"]), float(v["adaptation.gamma_k"]),
                                             float(v["adaptation.gamma_omega"])),
            initial_estimate=PlantParameters(scale * nominal.damping, scale * nominal.stiffness,
                                             float(v["initial_estimate.omega_z"])),
            values=dict(v),
        )

    @classmethod
    def from_files(cls, *paths: str | Path, overrides: Mapping[str, Value] | None = None) -> "LoopConfig":
        """Load ROS parameter YAML files as the loop's nodes would, then ``overrides``."""
        values = load_parameters(*paths)
        for name, value in (overrides or {}).items():
            if name not in SPECS:
                raise ParameterError(f"unknown parameter '{name}'")
            values[name] = check_value(SPECS[name], value)
        return cls.from_values(values)
