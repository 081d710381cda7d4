"""Benchmarks of the controllers: evaluation on seeded episodes, sweeps of envs × methods ×
seeds on Ray Tune (:mod:`.sweep`), side-by-side videos (:mod:`.video`)."""
