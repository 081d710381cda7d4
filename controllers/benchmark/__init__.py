"""Running controllers on the environments: seeded episodes and their statistics
(:mod:`~controllers.benchmark.episodes`), the evaluation command
(:mod:`~controllers.benchmark.evaluate`), the averaged LQR's gain sweep
(:mod:`~controllers.benchmark.gain_sweep`)."""
