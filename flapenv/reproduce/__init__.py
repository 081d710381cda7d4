"""Paper reproductions: ``python -m flapenv.reproduce {hawkmoth,bird,all}``.

Each model's report module exposes ``run(figures_dir=None, progress=True) -> (rows, data)``:
``rows`` is a list of :class:`~flapenv.reproduce.common.Row` (paper vs ours), ``data`` the
machine-readable results written by ``--json``.
"""
