"""Model studies: what the papers compute with each flier, built on the generic :mod:`analysis` core.

``analysis`` knows nothing about moths or birds; the glue that turns a flier into averaged
fields, trims, periodic orbits and trim cycles lives here, one module per flier:

hawkmoth   Hassan & Taha (2019) §4: exact and truncated VOC averaging, averaged trim and
           Jacobians, hover orbit + Floquet, single-body direct averaging, the hover trim cycle
           for the environments, sensitivity to the spec's [CHOICE]s.
bird       Ducci et al.: the level-flight limit cycle (flapping amplitude free) and its Floquet
           multipliers, the flapping-amplitude family of climbing and descending cycles, the
           effect of the lifting-line wake, the cycles the environments fly.

Solving and caching the environments' cycles for given parameters: :mod:`flapenv.trimming`; the
shipped cycle data: :mod:`flapenv.cycles`.
"""
