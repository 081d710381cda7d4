"""Deprecated: the model studies moved to :mod:`flapenv.studies` (``hawkmoth``, ``bird``) and
the trim solving to :mod:`flapenv.trimming`.

``flapenv.analyses.hawkmoth``, ``flapenv.analyses.bird`` and ``flapenv.analyses.trim`` still
import for one release (each is the new module itself, with a :class:`DeprecationWarning`), and
``python -m flapenv.analyses.trim`` still runs ``python -m flapenv.trimming``.
"""
