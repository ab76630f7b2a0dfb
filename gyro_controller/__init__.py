"""Control laws of the gyroscope (``laws``, numpy only) and the controller node."""
