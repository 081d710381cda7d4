"""The controllers need the ``[train]`` extra (python-control, OSQP, stable-baselines3)."""

import pytest

pytest.importorskip("control", reason="the controller tests need the [train] extra")
