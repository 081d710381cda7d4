"""Deprecated alias of :mod:`flapenv.studies.hawkmoth` (this module *is* that module once imported)."""

import importlib
import sys
import warnings

warnings.warn("flapenv.analyses.hawkmoth is deprecated, use flapenv.studies.hawkmoth", DeprecationWarning, stacklevel=2)
_new = importlib.import_module("flapenv.studies.hawkmoth")
sys.modules[__name__] = _new
