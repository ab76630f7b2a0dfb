"""Adaptive laws and the Lyapunov function (``adaptive``, numpy only) and the estimator node."""
