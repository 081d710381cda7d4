"""Deprecated alias of :mod:`flapenv.studies.bird` (this module *is* that module once imported)."""

import importlib
import sys
import warnings

warnings.warn("flapenv.analyses.bird is deprecated, use flapenv.studies.bird", DeprecationWarning, stacklevel=2)
_new = importlib.import_module("flapenv.studies.bird")
sys.modules[__name__] = _new
