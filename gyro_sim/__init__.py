"""gyro_loop's simulation package: core math, the pure loop, ROS plumbing, bags, graph and tools.

Layers, each importing only from those above it in this list:
``core`` (numpy) → ``gyro_controller.laws`` / ``gyro_estimator.adaptive`` →
``loop`` (schema, configuration, the pure loop, metrics) → ``ros`` (codec,
topics, node base, runtime) → the nodes → ``bag`` and ``graph`` → ``tools``.
"""
