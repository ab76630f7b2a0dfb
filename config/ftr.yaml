# The industry's loop on the paper's device: drive PLL + AGC on x at its resonance, force-to-rebalance
# and quadrature nulling on y; the rate demodulated from the rebalance force (gyro_controller/ftr.py,
# gyro_estimator/demodulator.py). An overlay: gyro_run config/abc.yaml config/ftr.yaml.
# The reference (q_d) of abc.yaml is not used by this law; its tracking-error metrics say nothing of it.
/**:
  ros__parameters:
    law: ftr
    estimator:
      method: demodulator
    ftr:
      amplitude: 1.0e-6          # [m]
      pll_bandwidth: 2.0         # units of omega0
      agc_bandwidth: 2.0
      rebalance_bandwidth: 2.0
      quadrature_bandwidth: 2.0
      sense_stiffness: 1000.0
      sense_damping: 10.0
    correction:
      gamma: [0.0, 0.0, 0.0]     # this law uses none: so that a device preset given before it (its loop's
                                 # correction) combines, e.g. config/gyros/paper_300k.yaml config/ftr.yaml
