"""Internals of :func:`analysis.shoot`, split the way scipy splits ``least_squares``.

problem  the multiple-shooting residual and its Jacobian (one assembly, dense or sparse)
lm       the Levenberg–Marquardt iteration on a problem
result   :class:`ShootingResult` and the cycle data (monodromy, Floquet, orbit on the grid)

:mod:`analysis.shooting` is the front end: it validates the arguments, builds the problem,
runs the solver and returns the result.
"""
