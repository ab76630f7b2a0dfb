"""Benchmark: the electronics' cost, computed (not a test): limits, ADC, and why a plain observer is not enough.

1. The ARW limit [°/√h] of config/abc.yaml's and config/ftr.yaml's true plants at 300 K against the pick-off
   noise, and with an ADC over ±2 µm at the control rate (``quantisation_asd``, added in quadrature).
2. A stationary Kalman filter on the *nominal* model (what the issue proposes) reading the true (+20 %) plant:
   the relative error of its velocity at each drive line, noise-free, for process noises q [model units]
   from 1e-12 to 1e-2 a period: the estimate of Ω_z needs ~1e-8.
3. Least squares on the posterior states of a Kalman filter on the *true* model: the information its
   white equation errors (L ν) claim, against the bound. It is larger than the bound, because the
   filter's predictions already hold the true Ω_z: its σ̂ would not be honest.

    python bench/readout_limits.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are

from gyro_sim.core.model import PlantParameters
from gyro_sim.core.plant import rk4_matrices
from gyro_sim.core.readout import READOUT_LEVELS, quantisation_asd, readout_psd
from gyro_sim.core.thermal import DEG_PER_ROOT_HOUR
from gyro_sim.loop.bound import readout_arw_limit
from gyro_sim.loop.config import LoopConfig

CONFIG = Path(__file__).resolve().parents[1] / "config"
C = np.hstack([np.eye(2), np.zeros((2, 2))])


def kalman_gain(phi: np.ndarray, q: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(L, S) of the stationary filter for x_{k+1} = Φ x_k + w (cov q), y = C x + v (cov r·I), scaled by r."""
    p = solve_discrete_are(phi.T, C.T, q / r, np.eye(2)) * r
    s = C @ p @ C.T + r * np.eye(2)
    return p @ C.T @ np.linalg.inv(s), s


def limits() -> None:
    print("| loop | " + " | ".join(f"{q:g} m/√Hz" for q in READOUT_LEVELS) + " | 16-bit ADC ±2 µm, 1e-13 | "
          "20-bit ADC ±2 µm, 1e-14 |\n|---|" + "---|" * (len(READOUT_LEVELS) + 2))
    for name in ("abc", "ftr"):
        cfg = LoopConfig.from_files(CONFIG / f"{name}.yaml", overrides={"noise.temperature": 300.0})
        rate = cfg.physical.omega0 / cfg.dt
        cells = [readout_arw_limit(cfg, q) for q in READOUT_LEVELS]
        for bits, q in ((16, 1e-13), (20, 1e-14)):
            cells.append(readout_arw_limit(cfg, float(np.hypot(q, quantisation_asd(bits, 2e-6, rate)))))
        print(f"| {name} | " + " | ".join(f"{(c or 0.0) * DEG_PER_ROOT_HOUR:.4g}" for c in cells) + " |")


def nominal_observer() -> None:
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"noise.temperature": 300.0})
    h = cfg.dt
    phi, gamma = rk4_matrices(cfg.plant, h)
    phi_o, gamma_o = rk4_matrices(cfg.nominal, h)
    r = readout_psd(1e-14, cfg.physical) / (2.0 * h)
    print("\n| q a period | velocity error, x line | y line |\n|---|---|---|")
    for qv in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2):
        q = np.zeros((4, 4))
        q[2, 2] = q[3, 3] = qv * h
        gain, _ = kalman_gain(phi_o, q, r)
        errors = []
        for axis, omega in enumerate(cfg.reference.frequency):
            z = np.exp(1j * omega * h)
            response = C @ np.linalg.solve(z * np.eye(4) - phi, gamma)
            u = np.linalg.solve(response, np.eye(2)[axis])  # the force of a unit position line
            x = np.linalg.solve(z * np.eye(4) - phi, gamma @ u)
            prior = np.linalg.solve(z * np.eye(4) - phi_o @ (np.eye(4) - gain @ C),
                                    phi_o @ gain @ (C @ x) + gamma_o @ u)
            posterior = prior + gain @ (C @ x - C @ prior)
            errors.append(np.abs(posterior[2:] - x[2:]).max() / np.abs(x[2:]).max())
        print(f"| {qv:g} | {errors[0]:.2g} | {errors[1]:.2g} |")


def one_step_regression() -> None:
    cfg = LoopConfig.from_files(CONFIG / "abc.yaml", overrides={"noise.temperature": 300.0})
    h = cfg.dt
    phi, _ = rk4_matrices(cfg.plant, h)
    assert cfg.thermal is not None
    q = cfg.thermal.factor @ cfg.thermal.factor.T
    eps = 1e-7
    moved = PlantParameters(cfg.plant.damping, cfg.plant.stiffness, cfg.plant.omega_z + eps)
    d_phi = (rk4_matrices(moved, h)[0] - phi) / eps
    print("\n| pick-off [m/√Hz] | bound [°/√h] | what LS on the filter's states claims [°/√h] |\n|---|---|---|")
    for qn in (1e-15, 1e-14, 1e-13):
        gain, s = kalman_gain(phi, q, readout_psd(qn, cfg.physical) / (2.0 * h))
        w = gain[2:] @ s @ gain[2:].T  # the velocity rows' equation errors L ν
        info = 0.0
        for axis, omega in enumerate(cfg.reference.frequency):
            line = np.zeros(2, dtype=complex)
            line[axis] = cfg.reference.amplitude[axis]
            g = (d_phi @ np.concatenate([line, 1j * omega * line]))[2:]
            info += 0.5 * float(np.real(g.conj() @ np.linalg.solve(w, g))) / h
        claimed = np.sqrt(cfg.physical.omega0 / info) * DEG_PER_ROOT_HOUR
        print(f"| {qn:g} | {(readout_arw_limit(cfg, qn) or 0.0) * DEG_PER_ROOT_HOUR:.4g} | {claimed:.3g} |")


if __name__ == "__main__":
    limits()
    nominal_observer()
    one_step_regression()
