"""One closed-loop run sampled on the control grid."""

from __future__ import annotations

from dataclasses import dataclass

from gyro_sim.core.model import Matrix, Vector


@dataclass(frozen=True)
class Trajectory:
    """One run, sampled at the control instants t_k = k·dt, k = 0 … N−1.

    Attributes:
        time: t_k (non-dimensional), shape (N,).
        state: [x, y, ẋ, ẏ] at t_k, shape (N, 4).
        control: u_k = [u_x, u_y], shape (N, 2).
        estimates: θ_k = (D̂_xx, D̂_xy, D̂_yy, K̂_xx, K̂_xy, K̂_yy, Ω̂_z), shape (N, 7),
            or None for a law without adaptation.
        final_state: x_N after the last period, shape (4,).
        estimate_stddev: 1σ of each estimate, shape (N, 9), ``NO_STDDEV`` where the estimator
            gives none; None for a law without adaptation.
        rate_output: The gyro's rate output o_k after the data through x_k and its 1σ (shape (N, 2),
            non-dimensional; ``NO_STDDEV`` where none): what 'imu' averages or samples. Least squares'
            is NaN at the steps a run did not ask for (``Members.run(output_every=…)``). None if not recorded.
        final_stddev: 1σ of θ at the last step, shape (9,), where ``estimate_stddev`` was not kept.
    """

    time: Vector
    state: Matrix
    control: Matrix
    estimates: Matrix | None
    final_state: Vector
    estimate_stddev: Matrix | None = None
    rate_output: Matrix | None = None
    final_stddev: Vector | None = None
