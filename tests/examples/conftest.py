"""The examples train with torch (the ``[train]`` extra)."""

import pytest

pytest.importorskip("torch", reason="the examples need the [train] extra")
