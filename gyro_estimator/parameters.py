"""The estimator node's parameters (group ``estimator``)."""

from __future__ import annotations

from gyro_estimator.estimators import ESTIMATORS
from gyro_sim.core.parameters import ParameterSpec

ESTIMATOR_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("imu.rate", "estimator", 1000.0,
                  "rate [Hz of physical time] of sensor_msgs/Imu on 'imu', stamped at the interval's last state. "
                  "What a message carries depends on the estimator: the gradient law's Omega^_z averaged over "
                  "the interval (a boxcar, first null at this rate: it carries the drive's ripple); least "
                  "squares', the demodulator's and the Kalman filter's rate output sampled at the interval's end "
                  "(their memory estimator.output_time is the anti-alias filter). The control rate omega0/dt must "
                  "be a whole multiple of it; 0 = off",
                  minimum=0.0, maximum=1e9),
    ParameterSpec("imu.rate_variance", "estimator", 1.2e7,
                  "variance [(rad/s)^2] that 'imu' states for an estimator without a 1 sigma (the gradient law): "
                  "1.2e7 = (3,420 rad/s)^2, the gradient law's zero-rate output on the paper's noise (datasheet)",
                  minimum=0.0, open_minimum=True),
    ParameterSpec("imu.frame_id", "estimator", "imu_link",
                  "header.frame_id of the 'imu' messages (REP 145's default frame of an IMU)"),
    ParameterSpec("estimator.method", "estimator", "gradient",
                  "estimator family: the paper's gradient law (eq. 16), least squares on the sampled-data "
                  "model (D, K, Omega_z and a constant disturbance, with 1 sigma), the demodulator of law "
                  "ftr (the rebalance force against the drive, with 1 sigma), or 'kalman': an extended Kalman filter "
                  "of q, dq and all nine estimates on the measured position (readout.position_noise > 0 or "
                  "readout.bits > 0; memory of Omega_z estimator.output_time; with 1 sigma)",
                  choices=tuple(ESTIMATORS)),
    ParameterSpec("estimator.prior_stddev", "estimator", [1.0, 1.0, 0.1, 100.0],
                  "least squares: 1 sigma of the initial estimate [D and K relative to the largest nominal "
                  "diagonal entry, Omega_z (units of omega0), d (non-dim force)]", length=4, minimum=0.0,
                  open_minimum=True),
    ParameterSpec("kalman.prior_stddev", "estimator", [0.5, 0.5, 0.1, 100.0],
                  "the Kalman filter: 1 sigma of the initial estimate [each D and K entry relative to its nominal "
                  "value, Omega_z (units of omega0), d (non-dim force)]", length=4, minimum=0.0, open_minimum=True,
                  maximum=1e6),
    ParameterSpec("kalman.matched_modes", "estimator", False,
                  "the Kalman filter: the device's modes are matched (k_yy = k_xx, trimmed so): the prior errors of "
                  "K_xx and K_yy are one (correlation 1), so the drive, which identifies K_xx, identifies K_yy; law "
                  "ftr at rest could not otherwise (it holds y at zero)"),
    ParameterSpec("estimator.prior_time", "estimator", 1.0,
                  "least squares: time the prior holds the estimate (non-dimensional); then it is dropped and the "
                  "estimate is plain least squares", minimum=0.0, maximum=1e3),
    ParameterSpec("estimator.forgetting", "estimator", 1.0,
                  "least squares: forgetting factor lambda; 1 = constant parameters", minimum=0.9, maximum=1.0),
    ParameterSpec("estimator.output_time", "estimator", 10.0,
                  "least squares, the demodulator and the Kalman filter: memory of the rate output on 'imu' and in "
                  "--rate-out "
                  "(non-dimensional time; 10 = 10 ms of physical time, a first-order low-pass with -3 dB at "
                  "1/(2 pi memory) = 16 Hz): Omega_z re-estimated with weights exp(-age/memory), D, K and d "
                  "from the estimate. The Kalman filter's Omega_z walks so as to have this memory on the nominal "
                  "model: on config/abc.yaml's true plant (less information through the pick-off) it is 12 ms, "
                  "-3 dB at 12.5 Hz",
                  minimum=0.0, open_minimum=True, maximum=1e6),
    ParameterSpec("estimator.jump_threshold", "estimator", 100.0,
                  "least squares: reset the disturbance's covariance when an innovation's chi-square exceeds "
                  "this many times the noise variance; 0 = never", minimum=0.0),
    ParameterSpec("adaptation.gamma_d", "estimator", 100.0, "gamma_D", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_k", "estimator", 100.0, "gamma_K", minimum=0.0, open_minimum=True,
                  read_only=False),
    ParameterSpec("adaptation.gamma_omega", "estimator", 100.0, "gamma_Omega", minimum=0.0,
                  open_minimum=True, read_only=False),
    ParameterSpec("initial_estimate.scale", "estimator", 1.0,
                  "D^(0) = scale D0, K^(0) = scale K0 (D0, K0 nominal)", minimum=0.0),
    ParameterSpec("initial_estimate.omega_z", "estimator", 0.0, "Omega^_z(0) (units of omega0)"),
)
