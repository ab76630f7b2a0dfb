# The paper's gradient law (eq. 16) without the correction, as an overlay that replaces a device preset's loop:
#   gyro_simulate config/abc.yaml config/gyros/paper_300k.yaml config/gradient.yaml
# (the law's overlay last, as config/ftr.yaml; config/abc.yaml alone is this loop already).
/**:
  ros__parameters:
    estimator:
      method: gradient
    correction:
      gamma: [0.0, 0.0, 0.0]
