"""Running controllers on the environments: seeded episodes and their statistics
(:mod:`~controllers.benchmark.episodes`), the evaluation command
(:mod:`~controllers.benchmark.evaluate`), the averaged LQR's gain sweep
(:mod:`~controllers.benchmark.gain_sweep`), sweeps of envs × methods × seeds on Ray Tune
(:mod:`~controllers.benchmark.sweep`) and side-by-side videos (:mod:`~controllers.benchmark.video`)."""
