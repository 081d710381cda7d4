"""Small systems with known answers, shared by the analysis tests."""

import numpy as np


def duffing(t, x, p):
    """x'' + d x' + a x + b x^3 = g cos(w t); p = (d, a, b, g, w)."""
    d, a, b, g, w = p
    return np.stack([x[..., 1], -d * x[..., 1] - a * x[..., 0] - b * x[..., 0] ** 3 + g * np.cos(w * t)], -1)


def duffing_jac(t, x, p):
    d, a, b, g, w = p
    J = np.zeros(x.shape + (2,))
    J[..., 0, 1] = 1.0
    J[..., 1, 0] = -a - 3.0 * b * x[..., 0] ** 2
    J[..., 1, 1] = -d
    return J


def vdp(t, x, p):
    """Forced van der Pol x'' - mu (1 - x^2) x' + x = g cos(w t); p = (mu, g, w)."""
    mu, g, w = p
    return np.stack([x[..., 1], mu * (1 - x[..., 0] ** 2) * x[..., 1] - x[..., 0] + g * np.cos(w * t)], -1)


def vdp_jac(t, x, p):
    mu, g, w = p
    J = np.zeros(x.shape + (2,))
    J[..., 0, 1] = 1.0
    J[..., 1, 0] = -2 * mu * x[..., 0] * x[..., 1] - 1.0
    J[..., 1, 1] = mu * (1 - x[..., 0] ** 2)
    return J


def mathieu(t, x, p):
    """x'' + (delta + eps cos t) x = 0; p = (delta, eps)."""
    delta, eps = p
    return np.stack([x[..., 1], -(delta + eps * np.cos(t)) * x[..., 0]], -1)


def mathieu_jac(t, x, p):
    delta, eps = p
    J = np.zeros(x.shape + (2,))
    J[..., 0, 1] = 1.0
    J[..., 1, 0] = -(delta + eps * np.cos(t))
    return J
