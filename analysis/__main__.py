"""Demo: Floquet analysis of two textbook periodic systems (``python -m analysis``)."""

import numpy as np

from . import monodromy, shoot


def _duffing(t, x, p):
    d, a, b, g, w = p
    return np.stack([x[..., 1], -d * x[..., 1] - a * x[..., 0] - b * x[..., 0] ** 3 + g * np.cos(w * t)], -1)


def _mathieu(t, x, p):
    delta, eps = p
    return np.stack([x[..., 1], -(delta + eps * np.cos(t)) * x[..., 0]], -1)


def main():
    p = (0.3, 1.0, 0.5, 0.8, 1.2)
    res = shoot(_duffing, 2 * np.pi / p[4], [3.0, -2.0], p, n_segments=4, n_steps=400)
    print("forced Duffing x'' + 0.3x' + x + 0.5x^3 = 0.8 cos 1.2t")
    print(f"  {res.message} after {res.nit} LM steps; x(0) = {res.x0}")
    for mu, lam in zip(res.floquet.multipliers, res.floquet.exponents):
        print(f"  multiplier {mu:.6f}   |mu| = {abs(mu):.6f}   exponent {lam:.6f}")
    print("Mathieu x'' + (delta + 0.2 cos t) x = 0: max |multiplier| across the first tongue")
    for delta in np.linspace(0.1, 0.4, 7):
        fr = monodromy(_mathieu, 2 * np.pi, np.zeros(2), (delta, 0.2), n_steps=400)
        print(f"  delta = {delta:.3f}: {np.max(np.abs(fr.multipliers)):.6f}{'  unstable' if fr.n_unstable else ''}")


if __name__ == "__main__":
    main()
