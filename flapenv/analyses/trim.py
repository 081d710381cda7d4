"""Deprecated alias of :mod:`flapenv.trimming` (this module *is* that module once imported)."""

import importlib
import sys
import warnings

_new = importlib.import_module("flapenv.trimming")

if __name__ == "__main__":  # python -m flapenv.analyses.trim
    warnings.warn("python -m flapenv.analyses.trim is deprecated, use python -m flapenv.trimming",
                  DeprecationWarning, stacklevel=1)
    _new.main()
else:
    warnings.warn("flapenv.analyses.trim is deprecated, use flapenv.trimming", DeprecationWarning, stacklevel=2)
    sys.modules[__name__] = _new
