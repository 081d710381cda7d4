"""Benchmarks of the analysis core (``pytest -m bench -s tests/benchmarks``).

Reports ratios measured in one run: the shooting/Floquet machinery's own overhead relative to
the time spent in the vector field and its Jacobian, and the speed-up of batched segment and
finite-difference-column evaluation over a per-segment loop.
"""

import time

import numpy as np
import pytest

from analysis import fd_stm, rk4, rk4_variational, shoot

pytestmark = pytest.mark.bench


class Timed:
    """Wraps a function and accumulates the time spent in it."""

    def __init__(self, fn):
        self.fn, self.seconds, self.calls = fn, 0.0, 0

    def __call__(self, *a):
        t = time.perf_counter()
        out = self.fn(*a)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return out


def lorenz96(t, x, p):
    """Forced Lorenz-96 ring (n = 40): cheap, vectorised, with a periodic forcing."""
    F = p + 0.5 * np.cos(2 * np.pi * t)
    F = np.asarray(F)[..., None]
    return (np.roll(x, -1, -1) - np.roll(x, 2, -1)) * np.roll(x, 1, -1) - x + F


def lorenz96_jac(t, x, p):
    n = x.shape[-1]
    J = np.zeros(x.shape + (n,))
    idx = np.arange(n)
    J[..., idx, idx] = -1.0
    J[..., idx, (idx + 1) % n] = np.roll(x, 1, -1)
    J[..., idx, (idx - 2) % n] = -np.roll(x, 1, -1)
    J[..., idx, (idx - 1) % n] = np.roll(x, -1, -1) - np.roll(x, 2, -1)
    return J


def damped_pendulum(t, x, p):
    return np.stack([x[..., 1], -0.4 * x[..., 1] - np.sin(x[..., 0]) + 1.2 * np.cos(t)], -1)


def damped_pendulum_jac(t, x, p):
    J = np.zeros(x.shape + (2,))
    J[..., 0, 1] = 1.0
    J[..., 1, 0] = -np.cos(x[..., 0])
    J[..., 1, 1] = -0.4
    return J


def test_shooting_overhead():
    f, fj = Timed(damped_pendulum), Timed(damped_pendulum_jac)
    t = time.perf_counter()
    res = shoot(f, 2 * np.pi, [0.5, 0.0], n_segments=8, n_steps=800, dfdx=fj, tol=1e-11)
    total = time.perf_counter() - t
    assert res.success
    inside = f.seconds + fj.seconds
    print(f"\nshooting (pendulum, S=8, 800 steps): total {total*1e3:.1f} ms, in f/dfdx {inside*1e3:.1f} ms, "
          f"machinery overhead {(total - inside) / inside:.1%} of vector-field time "
          f"({res.njev} Jacobian passes)")


def test_batched_segments_speedup():
    S, n, steps = 16, 2, 400
    x0 = np.tile([0.5, 0.1], (S, 1))
    tn = np.linspace(0, 2 * np.pi, S, endpoint=False)
    tau = 2 * np.pi / S
    t = time.perf_counter()
    for _ in range(5):
        rk4_variational(damped_pendulum, damped_pendulum_jac, tn, x0, tn + tau, steps // S, None)
    batched = (time.perf_counter() - t) / 5
    t = time.perf_counter()
    for _ in range(5):
        for k in range(S):
            rk4_variational(damped_pendulum, damped_pendulum_jac, tn[k], x0[k], tn[k] + tau, steps // S, None)
    loop = (time.perf_counter() - t) / 5
    print(f"\nvariational segments S={S}: batched {batched*1e3:.2f} ms, loop {loop*1e3:.2f} ms, speed-up {loop/batched:.1f}x")

    x = np.random.default_rng(0).normal(size=40) + 8.0
    t = time.perf_counter()
    fd_stm(lorenz96, 0.0, x, 0.25, 50, 8.0)
    batched = time.perf_counter() - t
    t = time.perf_counter()
    e = 1e-5 * (1 + np.abs(x))
    for j in range(40):
        for sgn in (1, -1):
            xx = x.copy()
            xx[j] += sgn * e[j]
            rk4(lorenz96, 0.0, xx, 0.25, 50, 8.0)
    loop = time.perf_counter() - t
    print(f"FD columns (Lorenz-96, n=40, 81 trajectories): batched {batched*1e3:.1f} ms, loop {loop*1e3:.1f} ms, "
          f"speed-up {loop/batched:.1f}x")


def test_variational_overhead_moderate_field():
    # Lorenz-96 ring (n = 40): a vector field of moderate cost; 4 segments batched.
    f, fj = Timed(lorenz96), Timed(lorenz96_jac)
    x = np.random.default_rng(1).normal(size=(4, 40)) + 2.0
    t = time.perf_counter()
    rk4_variational(f, fj, np.arange(4) * 0.25, x, np.arange(1, 5) * 0.25, 50, 2.0)
    total = time.perf_counter() - t
    inside = f.seconds + fj.seconds
    print(f"\nvariational RK4 (Lorenz-96 n=40, 4 segments): total {total*1e3:.1f} ms, in f/dfdx {inside*1e3:.1f} ms, "
          f"overhead {(total - inside) / inside:.1%}")


def test_shooting_overhead_on_the_project_models():
    """The same ratio on the two real vector fields (hover orbit, bird reference cycle)."""
    from flapenv.studies.bird import PAPER_GUESS
    from flapenv.models import hawkmoth as hm
    from flapenv.models.bird import BirdModel

    p = hm.HawkmothParams()
    Ud = p.U_dagger
    fh = Timed(lambda t, x, U: hm.f(t, x, p, U=U))
    from analysis import FixedCondition

    t = time.perf_counter()
    r = shoot(fh, p.period, np.array([0, -0.8288, 0, 0, 13.28, 0.0]), n_segments=1, n_steps=480, jac="fd",
              theta0=[1.07 * Ud], make_p=lambda th: (th[..., 0], 0.0), batched_theta=True,
              conditions=[FixedCondition(0, 0.0)], scale=[1e-2, 1, 1, 0.1, 100, 10], theta_scale=[Ud], tol=1e-9)
    total = time.perf_counter() - t
    assert r.success
    print(f"\nhawkmoth hover shooting: total {total:.2f} s, in f {fh.seconds:.2f} s, machinery overhead "
          f"{(total - fh.seconds) / fh.seconds:.1%}")
    bird = BirdModel()
    fb, jb = Timed(bird.f), Timed(bird.dfdx)
    t = time.perf_counter()
    r = shoot(fb, 0.25, PAPER_GUESS, n_segments=4, n_steps=150, dfdx=jb, tol=1e-5, lam0=1.0)
    total = time.perf_counter() - t
    assert r.success
    inside = fb.seconds + jb.seconds
    print(f"bird reference shooting: total {total:.2f} s, in f/dfdx {inside:.2f} s, machinery overhead "
          f"{(total - inside) / inside:.1%}")
