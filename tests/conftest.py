"""Test configuration shared by every folder (tests/<layer>/ mirrors the code).

Markers, declared in ``pyproject.toml``: ``bench`` (benchmarks, never in the default run:
``python -m pytest -m bench -s``) and ``slow`` (checks of more than about 10 s on 2 cores; in
the default run, ``-m "not slow"`` leaves them out for a quick loop).

Tests that need an extra skip cleanly without it (``pytest.importorskip`` in the folder's
``conftest.py`` or at the top of the module: ``tests/controllers`` needs ``[train]``, the sweep
tests ``[sweep]``, the SB3 adapter stable-baselines3), so an install with ``[dev]`` alone runs the analysis, model, study and env suites.
"""
