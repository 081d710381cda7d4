"""Tests of the actuated, per-member bird vector field (flapenv.models.bird.actuated).

The reference is the existing :class:`BirdModel` evaluated at each member's parameters; the
actuated model reorganises the same computation (shape/rotation split, mirror-folded 8x8 system,
batched LU) and must agree to round-off. Round-off is amplified by the kinematic backward
difference (|C| ~ 0.7 m, delta_kin = 2.5e-5 s: ~3e-12 m/s in v_kin), hence the tolerances.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import flapenv.models.bird.actuated as act
from flapenv.models.bird import (
    ActuatedBird,
    BirdModel,
    BirdParams,
    DiscretisationParams,
    body_wind,
    f_actuated,
    fixed_frame_velocities,
)
from flapenv.models.bird.lifting_line import build_wings

T = 0.25
X_REF = np.array([16.0, 0.5, 0.1, 0.01])
ATOL = 1e-10  # N, N m (loads are O(10))


def _states(n, seed=0, spread=0.4):
    return X_REF + np.random.default_rng(seed).normal(0.0, spread, (n, 4))


def _params(A=None, r_sh_z=None, mass=None, I_yy=None, base=None):
    p = BirdParams() if base is None else base
    if A is not None:
        p = p.with_amplitude(float(A))
    if r_sh_z is not None:
        p = dataclasses.replace(p, r_sh_z=float(r_sh_z))
    if mass is not None or I_yy is not None:
        body = dataclasses.replace(p.body, **{k: float(v) for k, v in
                                              (("mass", mass), ("I_yy", I_yy)) if v is not None})
        p = dataclasses.replace(p, body=body)
    return p


@pytest.fixture(scope="module")
def bird():
    return ActuatedBird(BirdParams())


# ---------------------------------------------------------------------------------------------
# structural claim: the wing shape does not depend on the shoulder angles (spec §4.3)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("A", [30.0, 43.5, 47.5])
def test_rotated_shape_equals_full_rebuild(bird, A):
    ts = np.array([0.0, 0.031, 0.0625, 0.1, 0.107, 0.12, 0.125, 0.14, 0.1875, 0.23])
    p = BirdParams().with_amplitude(A)
    wb = build_wings(ts, p.gait, p.wing, p.disc)
    assert np.any(wb.smoothing_passes > 1)  # the grid covers the smoothing window of §6.1
    model = BirdModel(p)
    b = p.wing.b_half
    for k, t in enumerate(ts):
        rw = bird.right_wing(float(t), A)
        np.testing.assert_allclose(rw["line"], wb.line[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["chat"], wb.chat[k, 0::2], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["normal"], wb.normal[k, 0::2], rtol=0, atol=1e-14)
        geo = model.geometry(float(t))  # merged line: right centres are the last 8
        np.testing.assert_allclose(rw["ell"], geo.ell[8:], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["line"][0::2] + [b, 0, 0], geo.centres[8:], atol=1e-14)
        np.testing.assert_allclose(rw["v_kin"], geo.v_kin[8:], rtol=0, atol=1e-9)
    # and the shape really is amplitude-independent: a different amplitude changes the geometry
    assert not np.allclose(bird.right_wing(0.1, A)["line"], bird.right_wing(0.1, A + 2)["line"])


# ---------------------------------------------------------------------------------------------
# equality with the existing model
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("A, r_sh_z", [(42.0, -0.05), (43.5, -0.05), (39.5, -0.04),
                                       (47.5, -0.06), (43.5, 0.0)])
def test_equals_bird_model_at_parameter_values(A, r_sh_z):
    p = _params(A, r_sh_z)
    ref = BirdModel(p)
    X = _states(5, seed=1)
    ts = np.array([0.0, 0.02, 0.0625, 0.11, 0.125, 0.14, 0.2, 0.249])
    # defaults come from the params; explicit values must give the same
    ab = ActuatedBird(p)
    for t in ts:
        f_ref = ref.f(t, X)
        np.testing.assert_allclose(ab.f(t, X), f_ref, rtol=0, atol=ATOL * 10)
        np.testing.assert_allclose(ab.loads(t, X, A_sx=A, r_sh_z=r_sh_z), ref.loads(t, X),
                                   rtol=0, atol=ATOL)
    # a model built on other params, driven to these values by the actions
    other = ActuatedBird(BirdParams())
    for t in ts[::3]:
        np.testing.assert_allclose(other.loads(t, X, A, r_sh_z), ref.loads(t, X), atol=ATOL)


def test_functional_interface(bird):
    X = _states(3, seed=2)
    p = _params(44.0, -0.055)
    np.testing.assert_allclose(f_actuated(0.05, X, 44.0, -0.055, params=BirdParams()),
                               BirdModel(p).f(0.05, X), atol=1e-9)
    np.testing.assert_allclose(f_actuated(0.05, X, params=bird), bird.f(0.05, X), atol=0)
    np.testing.assert_allclose(f_actuated(0.05, X), BirdModel().f(0.05, X), atol=1e-9)


@pytest.mark.parametrize("disc", [DiscretisationParams(kinematic_difference="consistent"),
                                  DiscretisationParams(resample_in_place=False)])
def test_equals_bird_model_across_smoothing_switch(disc):
    p = BirdParams(disc=disc).with_amplitude(44.0)
    ts = np.linspace(0.105, 0.109, 801)  # the switch is at t/T ~ 0.4279 for every A_sx
    sp = build_wings(ts, p.gait, p.wing, p.disc).smoothing_passes.sum(axis=1)
    t_sw = ts[np.flatnonzero(np.diff(sp))[0]]
    X = _states(4, seed=3)
    ref, ab = BirdModel(p), ActuatedBird(p)
    for t in t_sw + np.linspace(-1e-5, 4e-5, 11):  # includes t - delta_kin straddling it
        np.testing.assert_allclose(ab.loads(t, X), ref.loads(t, X), rtol=0, atol=ATOL)


# ---------------------------------------------------------------------------------------------
# per-member parameters == loop over the existing model
# ---------------------------------------------------------------------------------------------
def test_batched_per_member_equals_loop(bird):
    rng = np.random.default_rng(4)
    N = 24
    X = _states(N, seed=5)
    A = 43.5 + rng.uniform(-4, 4, N)
    rz = -0.05 + rng.uniform(-0.01, 0.01, N)
    wind = rng.normal(0, 2.0, (N, 2))
    ms = 1.0 + rng.uniform(-0.2, 0.2, N)
    Is = 1.0 + rng.uniform(-0.2, 0.2, N)
    for t in (0.07, rng.uniform(0, T, N)):  # shared t, then per-member t
        f = bird.f(t, X, A, rz, wind, ms, Is)
        tt = np.broadcast_to(t, (N,))
        for i in range(N):
            p = _params(A[i], rz[i], mass=1.2 * ms[i], I_yy=0.1 * Is[i])
            wx, wz = body_wind(X[i, 3], wind[i])
            xr = X[i] - [wx, wz, 0.0, 0.0]
            L = BirdModel(p).loads(tt[i], xr)  # loads at the air-relative velocity
            u, w, q, th = X[i]
            ref = np.array([-q * w - 9.81 * math.sin(th) + L[0] / p.body.mass,
                            q * u + 9.81 * math.cos(th) + L[1] / p.body.mass,
                            L[2] / p.body.I_yy, q])
            np.testing.assert_allclose(f[i], ref, rtol=0, atol=1e-9)


def test_batch_shapes_and_broadcasting(bird):
    X = _states(6, seed=6).reshape(2, 3, 4)
    A = np.array([41.0, 43.5, 46.0])
    wind = np.array([[[1.0, -0.5]], [[0.0, 0.3]]])  # (2, 1, 2)
    f = bird.f(0.1, X, A_sx=A, wind=wind)
    assert f.shape == (2, 3, 4)
    L = bird.loads(np.array([[0.1], [0.2]]), X, A_sx=A)
    assert L.shape == (2, 3, 3)
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(
                f[i, j], bird.f(0.1, X[i, j], A_sx=A[j], wind=wind[i, 0]), atol=1e-10)
            np.testing.assert_allclose(
                L[i, j], bird.loads((0.1, 0.2)[i], X[i, j], A_sx=A[j]), atol=1e-10)
    assert bird.f(0.1, X[0, 0]).shape == (4,)
    assert bird.f(0.1, np.empty((0, 4))).shape == (0, 4)


def test_shared_geometries_dedupe_memo_threads_and_fallback(monkeypatch):
    rng = np.random.default_rng(7)
    N = 300
    X = _states(N, seed=8)
    pairs_t = np.array([0.01, 0.1, 0.2])
    pairs_A = np.array([41.0, 44.0, 46.5])
    k = rng.integers(0, 3, N)
    t, A = pairs_t[k], pairs_A[k]
    plain = ActuatedBird(dedupe=False)
    ref = plain.loads(t, X, A)
    dd = ActuatedBird(dedupe=True)
    np.testing.assert_allclose(dd.loads(t, X, A), ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(dd.loads(0.1, X, A), plain.loads(0.1, X, A), atol=1e-11)
    # memo: repeated (t, A) reuse the geometry; changed contents of the same array do not
    A2 = 43.5 + rng.uniform(-4, 4, N)
    first = plain.loads(0.05, X, A2)
    hits = plain.cache_info()["geometry_hits"]
    np.testing.assert_array_equal(plain.loads(0.05, X, A2), first)
    assert plain.cache_info()["geometry_hits"] == hits + 1
    A2[:10] += 1.0
    changed = plain.loads(0.05, X, A2)
    assert np.all(np.abs(changed[:10] - first[:10]).max(axis=1) > 1e-6)
    np.testing.assert_array_equal(changed[10:], first[10:])
    # threads split the batch; same numbers
    thr = ActuatedBird(n_threads=2, thread_min=64)
    np.testing.assert_allclose(thr.loads(t, X, A2), plain.loads(t, X, A2), rtol=0, atol=1e-11)
    # LAPACK fallback path (forced for every geometry) gives the same solution
    monkeypatch.setattr(act, "_PIVOT_INV_MAX", 0.0)
    fb = ActuatedBird()
    np.testing.assert_allclose(fb.loads(t, X, A2), plain.loads(t, X, A2), rtol=0, atol=1e-11)
    assert fb.cache_info()["lapack_fallbacks"] > 0


def test_finite_over_period_for_action_ranges(bird):
    X = _states(32, seed=9, spread=1.0)
    n = 32
    A = np.tile(np.linspace(39.5, 47.5, 8), 4)
    rz = np.repeat(np.linspace(-0.06, -0.04, 4), 8)
    for t in np.arange(64) * T / 64:
        f = bird.f(t, X[:n], A, rz, wind=[2.0, -1.0], mass_scale=1.1, inertia_scale=0.9)
        assert np.all(np.isfinite(f))
    # LU without pivoting is adequate for the whole admissible range: no fallback needed
    for t in np.arange(32) * T / 32:
        assert np.all(np.isfinite(bird.f(t, X[:8], np.linspace(1.0, 89.0, 8))))
    assert bird.cache_info()["lapack_fallbacks"] == 0


# ---------------------------------------------------------------------------------------------
# wind
# ---------------------------------------------------------------------------------------------
def test_body_wind_signs():
    th = np.array([0.0, 0.3, -0.7, math.pi / 2])
    # at theta = 0 body and inertial axes coincide
    np.testing.assert_allclose(body_wind(0.0, [3.0, -2.0]), (3.0, -2.0))
    # nose up by 90 deg: body z' (down in the body) points forward-horizontal
    np.testing.assert_allclose(body_wind(math.pi / 2, [1.0, 0.0]), (0.0, 1.0), atol=1e-15)
    # a wind equal to the bird's own inertial velocity gives zero relative air velocity
    x = np.stack([np.full(4, 16.0), np.full(4, 0.5), np.zeros(4), th], axis=-1)
    U_ff, W_ff_up = fixed_frame_velocities(x)
    wx, wz = body_wind(th, np.stack([U_ff, -W_ff_up], axis=-1))
    np.testing.assert_allclose(wx, x[:, 0], atol=1e-13)
    np.testing.assert_allclose(wz, x[:, 1], atol=1e-13)


def test_constant_wind_equals_shifted_relative_velocity(bird):
    ref = BirdModel(BirdParams())
    X = _states(6, seed=10)
    X[:, 3] = np.linspace(-0.4, 0.4, 6)
    wind = np.array([-3.0, 1.5])  # 3 m/s headwind, 1.5 m/s downdraft
    for t in (0.0, 0.09, 0.17):
        f = bird.f(t, X, wind=wind)
        wx, wz = body_wind(X[:, 3], wind)
        Xr = X.copy()
        Xr[:, 0] -= wx
        Xr[:, 1] -= wz
        L = ref.loads(t, Xr)
        np.testing.assert_allclose(bird.loads(t, X, wind=wind), L, atol=ATOL)
        np.testing.assert_allclose(f, bird.rhs(X, L), atol=1e-9)
        # the kinematic terms use the inertial velocity, not the relative one
        np.testing.assert_allclose(f[:, 0], -X[:, 2] * X[:, 1] - 9.81 * np.sin(X[:, 3])
                                   + L[:, 0] / 1.2, atol=1e-9)
    # at theta = 0 a headwind is simply more airspeed
    x0 = X_REF.copy()
    x0[3] = 0.0
    np.testing.assert_allclose(bird.loads(0.05, x0, wind=[-2.0, 0.0]),
                               ref.loads(0.05, x0 + [2.0, 0, 0, 0]), atol=ATOL)


# ---------------------------------------------------------------------------------------------
# mass and inertia scales
# ---------------------------------------------------------------------------------------------
def test_mass_and_inertia_scales(bird):
    X = _states(5, seed=11)
    ms = np.array([0.8, 1.0, 1.1, 1.25, 0.9])
    Is = np.array([1.2, 0.85, 1.0, 1.05, 0.95])
    t = 0.13
    u, w, q, th = X.T
    kin = np.stack([-q * w - 9.81 * np.sin(th), q * u + 9.81 * np.cos(th),
                    np.zeros(5), q], axis=-1)
    # zero loads: the scales change nothing (they only divide the loads)
    np.testing.assert_array_equal(bird.rhs(X, np.zeros((5, 3)), ms, Is), kin)
    f1 = bird.f(t, X)
    fs = bird.f(t, X, mass_scale=ms, inertia_scale=Is)
    np.testing.assert_allclose(fs[:, :2] - kin[:, :2], (f1[:, :2] - kin[:, :2]) / ms[:, None],
                               rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(fs[:, 2], f1[:, 2] / Is, rtol=1e-13)
    np.testing.assert_array_equal(fs[:, 3], f1[:, 3])
    L = bird.loads(t, X)
    np.testing.assert_allclose((fs - kin)[:, 0], L[:, 0] / (1.2 * ms), rtol=1e-12)
    np.testing.assert_allclose((fs - kin)[:, 2], L[:, 2] / (0.1 * Is), rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# bad inputs
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(x=np.ones((3, 3))), "x"),
    (dict(x=[16.0, np.nan, 0.0, 0.0]), "x"),
    (dict(t=np.nan), "t"),
    (dict(t=np.zeros(4)), "t"),
    (dict(A_sx=0.0), "A_sx"),
    (dict(A_sx=90.0), "A_sx"),
    (dict(A_sx=-5.0), "A_sx"),
    (dict(A_sx=[43.0, np.inf, 43.0]), "A_sx"),
    (dict(A_sx=np.full(4, 43.0)), "A_sx"),
    (dict(r_sh_z=0.21), "r_sh_z"),
    (dict(r_sh_z=[-0.05, -0.3, -0.05]), "r_sh_z"),
    (dict(r_sh_z=np.nan), "r_sh_z"),
    (dict(wind=[1.0, 2.0, 3.0]), "wind"),
    (dict(wind=np.zeros((4, 2))), "wind"),
    (dict(wind=[np.nan, 0.0]), "wind"),
    (dict(mass_scale=0.0), "mass_scale"),
    (dict(mass_scale=[1.0, -1.0, 1.0]), "mass_scale"),
    (dict(inertia_scale=np.nan), "inertia_scale"),
    (dict(inertia_scale=np.ones(2)), "inertia_scale"),
])
def test_bad_inputs_raise_value_error_naming_the_argument(bird, kwargs, match):
    args = dict(t=0.1, x=_states(3))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        bird.f(**args)


def test_bad_construction():
    with pytest.raises(ValueError, match="circulation"):
        ActuatedBird(BirdParams.authors_code())
    with pytest.raises(ValueError, match="n_ll"):
        ActuatedBird(BirdParams(disc=DiscretisationParams(n_ll=15)))
    with pytest.raises(ValueError, match="cache_size"):
        ActuatedBird(cache_size=0)
    with pytest.raises(TypeError, match="params"):
        ActuatedBird(params="default")
    with pytest.raises(ValueError, match="times"):
        ActuatedBird().prefetch([0.0, np.nan])


def test_small_shape_cache_eviction_is_safe():
    X = _states(4, seed=12)
    A = np.array([41.0, 43.0, 45.0, 47.0])
    ref = ActuatedBird()
    small = ActuatedBird(cache_size=4)
    expected = ref.loads(0.1, X, A)
    np.testing.assert_allclose(small.loads(0.1, X, A), expected, atol=1e-12)
    small.loads(np.array([0.2, 0.3, 0.0, 0.05]), X)  # refills every slot, 0.1 evicted
    assert 0.1 not in small._tables.slot
    # the memoised geometry of (0.1, A) must not read the refilled slot
    np.testing.assert_allclose(small.loads(0.1, X, A), expected, atol=1e-12)
    # a call needing cached and new times keeps the cached ones it needs
    ts = np.array([0.2, 0.3, 0.11, 0.12])
    np.testing.assert_allclose(small.loads(ts, X, A), ref.loads(ts, X, A), atol=1e-12)
    with pytest.raises(ValueError, match="cache_size"):
        small.loads(np.linspace(0.0, 0.2, 5), _states(5))
