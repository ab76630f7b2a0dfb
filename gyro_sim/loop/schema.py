"""The one parameter schema of the loop: every node's declarations, gathered."""

from __future__ import annotations

from gyro_controller.parameters import CONTROLLER_PARAMETERS
from gyro_estimator.parameters import ESTIMATOR_PARAMETERS
from gyro_sim.core.parameters import CORE_PARAMETERS, Schema

SCHEMA = Schema(CORE_PARAMETERS, CONTROLLER_PARAMETERS, ESTIMATOR_PARAMETERS)
"""Every parameter of every gyro_loop node, in the order the README lists them."""
