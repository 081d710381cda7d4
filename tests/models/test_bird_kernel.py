"""Tests of the compiled bird kernel (``flapenv.models.bird.kernel``) through :class:`BirdFlier`
and :class:`BirdModel`, against the numpy oracle of earlier versions (``tests/models/_bird_oracle.py``):
field and loads on random states, amplitudes, offsets, winds and scales; the analytic Jacobian;
the compiled RK4 loop; grid-index tables; non-finite members; argument errors.

Relative differences are max-norm relative (max |a - b| / max |b| over the batch).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analysis import rk4
from flapenv.models.bird import BirdFlier, BirdModel, BirdParams, body_wind
from flapenv.models.bird.tables import shape_data
from flapenv.models.protocol import Mods

from . import _bird_oracle as oracle

T = 0.25
X_REF = np.array([16.0, 0.5, 0.1, 0.01])


def _rel(a, b):
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


def _case(N, seed):
    rng = np.random.default_rng(seed)
    X = X_REF + rng.normal(0.0, [2.0, 1.0, 0.5, 0.3], (N, 4))
    A_deg = 43.5 + rng.uniform(-5.0, 5.0, N)
    rz = -0.05 + rng.uniform(-0.02, 0.02, N)
    wind = rng.normal(0.0, 2.0, (N, 2))
    ms = 1.0 + rng.uniform(-0.3, 0.3, N)
    Is = 1.0 + rng.uniform(-0.3, 0.3, N)
    t = rng.uniform(0.0, T, N)
    return t, X, A_deg, rz, wind, ms, Is


def _u(A_deg, rz):
    return np.stack(np.broadcast_arrays(np.radians(A_deg), rz), axis=-1)


@pytest.fixture(scope="module")
def bird():
    return BirdFlier()


@pytest.fixture(scope="module")
def numpy_bird():
    return oracle.ActuatedBird(BirdParams())


# ---------------------------------------------------------------------------------------------
# field and loads vs the numpy oracles
# ---------------------------------------------------------------------------------------------
def test_field_and_loads_vs_numpy_per_member_oracle(bird, numpy_bird, capsys):
    """Same tables, same folded system: round-off only."""
    t, X, A, rz, wind, ms, Is = _case(64, seed=0)
    f = bird.f(t, X, _u(A, rz), wind=wind, mods=Mods(ms, Is))
    L = bird.loads(t, X, _u(A, rz), wind=wind)
    f0 = numpy_bird.f(t, X, A, rz, wind, ms, Is)
    L0 = numpy_bird.loads(t, X, A, rz, wind)
    rf, rL = _rel(f, f0), _rel(L, L0)
    with capsys.disabled():
        print(f"\nkernel vs numpy per-member oracle: field {rf:.1e}, loads {rL:.1e} (max rel.)")
    assert rf <= 1e-11 and rL <= 1e-11


def test_field_loads_and_derivatives_vs_full_system_oracle(capsys):
    """The full 16-element line and 16x16 system on a full geometry rebuild for each member's
    amplitude and offset (the former BirdModel), with the wind as a shift of the airspeed."""
    t, X, A, rz, wind, ms, Is = _case(12, seed=1)
    bird = BirdFlier()
    f, J = bird.f_and_dfdx(t, X, _u(A, rz), wind=wind, mods=Mods(ms, Is))
    L = bird.loads(t, X, _u(A, rz), wind=wind)
    N = len(t)
    L0, dL0, f0, dL = np.empty((N, 3)), np.empty((N, 3, 3)), np.empty((N, 4)), np.empty((N, 3, 3))
    for i in range(N):
        p = dataclasses.replace(BirdParams().with_amplitude(A[i]), r_sh_z=float(rz[i]))
        ref = oracle.FullModel(p)
        wx, wz = body_wind(X[i, 3], wind[i])
        L0[i], dL0[i] = ref.load_derivatives(t[i], X[i] - [wx, wz, 0.0, 0.0])
        f0[i] = ref.rhs(X[i], L0[i], ms[i], Is[i])
        # d(F, M)/d(u, w, q) from the Jacobian rows: J[:3, :3] = dL / (m, m, I) + kinematics
        u, w, q = X[i, :3]
        m, I = 1.2 * ms[i], 0.1 * Is[i]
        dL[i] = J[i, :3, :3] * np.array([[m], [m], [I]])
        dL[i, 0, 1] += q * m
        dL[i, 0, 2] += w * m
        dL[i, 1, 0] -= q * m
        dL[i, 1, 2] -= u * m
    worst = {"field": _rel(f, f0), "loads": _rel(L, L0), "dL": _rel(dL, dL0)}
    with capsys.disabled():
        print("\nkernel vs full-system oracle (max rel.): "
              + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= 1e-11


@pytest.mark.parametrize("params", [BirdParams(), BirdParams.authors_code(),
                                    BirdParams.authors_code(circulation_tol=1e-2)])
def test_bird_model_vs_full_system_oracle(params):
    """BirdModel = the kernel with A_sx fixed; in parity mode the authors' relaxed iteration
    runs in the kernel on the folded system (same pass counts as the full one)."""
    t, X, *_ = _case(16, seed=2)
    model, ref = BirdModel(params), oracle.FullModel(params)
    L, dL = model.load_derivatives(t, X)
    L0, dL0 = ref.load_derivatives(t, X)
    assert _rel(L, L0) <= 1e-11 and _rel(dL, dL0) <= 1e-11
    if params.aero.circulation == "parity":
        for k in range(4):
            d = model.details(t[k], X[k])
            _, _, info = oracle.loads_batch(ref.frame(t[k]), X[k:k + 1], params.r_sh_z,
                                            params.body.rho, params.aero, details=True)
            assert d["passes"][0] == info["passes"][0]
            np.testing.assert_allclose(d["gamma"], info["gamma"], rtol=0, atol=1e-11)


# ---------------------------------------------------------------------------------------------
# analytic Jacobian
# ---------------------------------------------------------------------------------------------
def test_analytic_jacobian_vs_central_differences(bird):
    t, X, A, rz, wind, ms, Is = _case(8, seed=3)
    u = _u(A, rz)
    kw = dict(wind=wind, mods=Mods(ms, Is))
    _, J = bird.f_and_dfdx(t, X, u, **kw)
    Jfd = np.empty_like(J)
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1e-6 * (1.0 + np.abs(X[:, j]).max())
        Jfd[:, :, j] = (bird.f(t, X + e, u, **kw) - bird.f(t, X - e, u, **kw)) / (2 * e[j])
    assert np.abs(J - Jfd).max() <= 1e-7 * np.abs(J).max()
    # the wind makes the loads depend on theta: a non-trivial theta column
    _, J0 = bird.f_and_dfdx(t, X, u, mods=Mods(ms, Is))
    assert np.abs(J[:, :3, 3] - J0[:, :3, 3]).max() > 1e-3
    np.testing.assert_array_equal(J0[:, 1, 3], -9.81 * np.sin(X[:, 3]))  # not + (paper typo)
    f, J1 = bird.f_and_dfdx(t, X, u, **kw)
    np.testing.assert_array_equal(f, bird.f(t, X, u, **kw))  # one evaluation, same field


# ---------------------------------------------------------------------------------------------
# compiled RK4
# ---------------------------------------------------------------------------------------------
def test_advance_vs_rk4_of_the_oracle(bird, numpy_bird):
    t0, X, A, rz, _, ms, Is = _case(6, seed=4)
    k0 = np.random.default_rng(5).integers(0, 160, len(X))
    h = bird.grid_step
    t0 = bird.grid_times[k0]
    wind = np.random.default_rng(6).normal(0.0, 1.0, (len(X), 12, 2))
    res = bird.advance(t0, X, _u(A, rz), h, 12, wind=wind, mods=Mods(ms, Is))
    assert res.ok.all()
    x = X.copy()
    for j in range(12):  # oracle: analysis.rk4 one step at a time with that step's wind
        x = rk4(lambda tt, xx, _: numpy_bird.f(tt, xx, A, rz, wind[:, j], ms, Is),
                t0 + j * h, x, t0 + (j + 1) * h, 1).x
    assert _rel(res.x, x) <= 1e-12
    # by grid index, and off the grid (float-time tables) the same
    res_k = bird.advance_grid(k0, X, _u(A, rz), 12, wind=wind, mods=Mods(ms, Is))
    np.testing.assert_array_equal(res_k.x, res.x)
    off = BirdFlier(n_grid=None).advance(t0, X, _u(A, rz), h, 12, wind=wind,
                                         mods=Mods(ms, Is))
    assert _rel(off.x, res.x) <= 1e-12
    # held wind (N, 2) = the same value every step
    w2 = wind[:, 0]
    np.testing.assert_array_equal(
        bird.advance(t0, X, _u(A, rz), h, 12, wind=w2).x,
        bird.advance(t0, X, _u(A, rz), h, 12, wind=np.repeat(w2[:, None], 12, axis=1)).x)
    # raw entry point (environments) = checked one
    xr, okr = bird.advance_raw(t0, X, _u(A, rz), h, 12, wind, ms, Is)
    np.testing.assert_array_equal(xr, res.x)
    assert okr.all()


def test_advance_equals_bird_model_rk4_at_nominal_inputs(bird):
    """BirdModel (float-time tables, full RK4 in Python) and the compiled loop on the grid."""
    x0 = np.array([[17.4, 0.9, 0.05, 0.02], [18.0, 0.5, 0.1, 0.01]])
    h = bird.grid_step
    ref = rk4(BirdModel().f, 0.0, x0, 40 * h, 40).x
    res = bird.advance([0.0, 0.0], x0, None, h, 40)
    assert _rel(res.x, ref) <= 1e-11


def test_grid_slots_equal_float_time_tables(bird):
    fl = BirdFlier(n_grid=160, t0=0.01)
    fl.set_grid(0.01, 160)
    tb = fl._tables
    times = 0.01 + np.arange(320) * (T / 320)
    data = shape_data(times, fl.params)
    for name, arr in zip(("S", "So", "rx", "hc", "sod", "tt"), tb.arrays):
        np.testing.assert_allclose(arr[:320], data[name], rtol=0, atol=1e-15)
    # a grid time computed another way (t0 + k h, one period later) maps to the same slots
    x = np.broadcast_to(X_REF, (5, 4))
    k = np.array([0, 3, 77, 159, 100])
    t_env = 0.01 + (k + 160) * fl.grid_step
    nogrid = BirdFlier(n_grid=None)
    np.testing.assert_allclose(fl.f(t_env, x), nogrid.f(0.01 + k * fl.grid_step, x),
                               rtol=0, atol=1e-9)
    built = tb.info()["built"]
    for k0 in range(0, 160, 7):  # a period of decisions: no table is built again
        fl.advance(0.01 + k0 * fl.grid_step + np.zeros(3), x[:3], None, fl.grid_step, 80)
    assert tb.info()["built"] == built == 320
    assert tb.info()["misses"] == 0


def test_non_finite_member_frozen_others_proceed(bird):
    X = np.array([[16.0, 0.5, 0.1, 0.01], [1e150, 0.5, 0.1, 0.01], [np.nan, 0.0, 0.0, 0.0],
                  [17.0, 0.4, 0.0, 0.02]])
    h = bird.grid_step
    res = bird.advance(np.zeros(4), X, None, h, 20)
    np.testing.assert_array_equal(res.ok, [True, False, False, True])
    assert np.all(np.isfinite(res.x[[0, 1, 3]]))
    assert np.isnan(res.x[2, 0])  # a non-finite start is returned as is
    ref = bird.advance(np.zeros(2), X[[0, 3]], None, h, 20)
    np.testing.assert_array_equal(res.x[[0, 3]], ref.x)
    # the frozen member stopped at its last finite state
    for n in range(20):
        r = bird.advance(np.zeros(1), X[1:2], None, h, n)
        if not r.ok[0]:
            break
        last = r.x
    np.testing.assert_array_equal(res.x[1], last[0])
    # f of non-finite states: non-finite rows, no exception
    f = bird.f(0.0, X)
    assert np.all(np.isfinite(f[[0, 3]])) and not np.all(np.isfinite(f[2]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(x=np.ones((2, 3))), "x"),
    (dict(x=np.ones(4)), "x"),
    (dict(t0=[0.0, np.nan]), "t0"),
    (dict(t0=np.zeros(3)), "t0"),
    (dict(h=0.0), "h"),
    (dict(h=np.nan), "h"),
    (dict(n_steps=-1), "n_steps"),
    (dict(n_steps=2.0), "n_steps"),
    (dict(u=[[1.7, -0.05]]), "A_sx"),
    (dict(u=[[0.75, 0.5]]), "r_sh_z"),
    (dict(wind=np.zeros((2, 3, 2))), "wind"),
    (dict(wind=np.full((2, 2), np.inf)), "wind"),
    (dict(mods=Mods(mass_scale=-1.0)), "mass_scale"),
])
def test_advance_bad_inputs(bird, kwargs, match):
    args = dict(t0=np.zeros(2), x=np.broadcast_to(X_REF, (2, 4)), u=None, h=bird.grid_step,
                n_steps=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        bird.advance(**args)


def test_advance_grid_and_set_grid_errors():
    with pytest.raises(ValueError, match="grid"):
        BirdFlier(n_grid=None).advance_grid([0], X_REF[None], None, 1)
    with pytest.raises(ValueError, match="k0"):
        BirdFlier().advance_grid([0.5], X_REF[None], None, 1)
    with pytest.raises(ValueError, match="n_grid"):
        BirdFlier().set_grid(0.0, 0)
    with pytest.raises(ValueError, match="t0"):
        BirdFlier().set_grid(math.inf, 160)


def test_off_grid_advance_chunks_through_a_small_cache():
    fl = BirdFlier(n_grid=None, cache_size=50)
    X = np.broadcast_to(X_REF, (5, 4))
    t0 = np.array([0.0, 0.001, 0.002, 0.003, 0.0041])
    res = fl.advance(t0, X, None, 0.0015, 10)  # 21 stage times per start, 2 starts per chunk
    ref = BirdFlier(n_grid=None).advance(t0, X, None, 0.0015, 10)
    np.testing.assert_allclose(res.x, ref.x, rtol=1e-13)  # tables built in other batches
    with pytest.raises(ValueError, match="cache_size"):
        fl.advance(t0, X, None, 0.0015, 30)
