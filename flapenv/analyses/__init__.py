"""Model-specific analyses built on the generic :mod:`analysis` core.

``analysis`` knows nothing about moths or birds; the glue that turns a model into averaged
fields, trims, periodic orbits and trim cycles lives here, one module per model:

hawkmoth   Hassan & Taha (2019) §4: exact and truncated VOC averaging, averaged trim and
           Jacobians, hover orbit + Floquet, single-body direct averaging, trim cycle for the
           environments, sensitivity to the spec's [CHOICE]s.
"""
