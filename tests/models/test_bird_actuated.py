"""Tests of the per-member-actuated bird (:class:`flapenv.models.bird.BirdFlier`): inputs
u = (A_sx [rad], r_sh_z [m]), wind, mass/inertia scales.

The reference is the full 16-element numpy implementation of earlier versions on a full
geometry rebuild for each member's own parameters (``tests/models/_bird_oracle.py``, ``FullModel``):
the flier reorganises the same computation (rotation of tabulated shapes, mirror-folded 8x8
system, compiled kernel) and must agree to round-off. Round-off is amplified by the kinematic
backward difference (|C| ~ 0.7 m, delta_kin = 2.5e-5 s: ~3e-12 m/s in v_kin), hence the
tolerances.
"""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

from flapenv.models.bird import (
    BirdFlier,
    BirdModel,
    BirdParams,
    DiscretisationParams,
    body_wind,
    fixed_frame_velocities,
)
from flapenv.models.bird.lifting_line import build_wings
from flapenv.models.protocol import AdvanceResult, Flier, Mods

from ._bird_oracle import FullModel

T = 0.25
X_REF = np.array([16.0, 0.5, 0.1, 0.01])
ATOL = 1e-10  # N, N m (loads are O(10))


def _states(n, seed=0, spread=0.4):
    return X_REF + np.random.default_rng(seed).normal(0.0, spread, (n, 4))


def _params(A_deg=None, r_sh_z=None, mass=None, I_yy=None, base=None):
    p = BirdParams() if base is None else base
    if A_deg is not None:
        p = p.with_amplitude(float(A_deg))
    if r_sh_z is not None:
        p = dataclasses.replace(p, r_sh_z=float(r_sh_z))
    if mass is not None or I_yy is not None:
        body = dataclasses.replace(p.body, **{k: float(v) for k, v in
                                              (("mass", mass), ("I_yy", I_yy)) if v is not None})
        p = dataclasses.replace(p, body=body)
    return p


def _u(A_deg, r_sh_z):
    A, rz = np.broadcast_arrays(np.radians(np.asarray(A_deg, float)), np.asarray(r_sh_z, float))
    return np.stack((A, rz), axis=-1)


@pytest.fixture(scope="module")
def bird():
    return BirdFlier(BirdParams())


def test_is_a_flier(bird):
    assert isinstance(bird, Flier)
    assert bird.name == "bird" and bird.state_names == ("u", "w", "q", "theta")
    assert bird.input_names == ("A_sx", "r_sh_z")
    assert bird.period == 0.25
    np.testing.assert_allclose(bird.u_nominal, [math.radians(42.0), -0.05], rtol=1e-15)
    assert bird.n_grid == 160 and bird.grid_step == pytest.approx(T / 160)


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
        rw = bird.right_wing(float(t), math.radians(A))
        np.testing.assert_allclose(rw["line"], wb.line[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["chat"], wb.chat[k, 0::2], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["normal"], wb.normal[k, 0::2], rtol=0, atol=1e-14)
        geo = model.geometry(float(t))  # merged line: right centres are the last 8
        np.testing.assert_allclose(rw["ell"], geo.ell[8:], rtol=0, atol=1e-14)
        np.testing.assert_allclose(rw["line"][0::2] + [b, 0, 0], geo.centres[8:], atol=1e-14)
        np.testing.assert_allclose(rw["v_kin"], geo.v_kin[8:], rtol=0, atol=1e-9)
    # and the shape really is amplitude-independent: a different amplitude changes the geometry
    a = math.radians(A)
    assert not np.allclose(bird.right_wing(0.1, a)["line"], bird.right_wing(0.1, a + 0.03)["line"])


# ---------------------------------------------------------------------------------------------
# per-member amplitude and offset == a full rebuild with those parameters
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("A, r_sh_z", [(42.0, -0.05), (43.5, -0.05), (39.5, -0.04),
                                       (47.5, -0.06), (43.5, 0.0)])
def test_equals_full_rebuild_at_parameter_values(A, r_sh_z):
    p = _params(A, r_sh_z)
    ref = FullModel(p)
    X = _states(5, seed=1)
    ts = np.array([0.0, 0.02, 0.0625, 0.11, 0.125, 0.14, 0.2, 0.249])
    own = BirdFlier(p)  # defaults come from the params
    other = BirdFlier(BirdParams())  # driven to these values by the inputs
    u = _u(A, r_sh_z)
    for t in ts:
        np.testing.assert_allclose(own.f(t, X), ref.f(t, X), rtol=0, atol=ATOL * 10)
        np.testing.assert_allclose(other.loads(t, X, u), ref.loads(t, X), rtol=0, atol=ATOL)
    # BirdModel is the same kernel with A_sx fixed
    Xb = np.broadcast_to(X, (len(ts),) + X.shape)
    np.testing.assert_allclose(BirdModel(p).f(ts[:, None], Xb), own.f(ts[:, None], Xb),
                               rtol=0, atol=1e-10)


@pytest.mark.parametrize("disc", [DiscretisationParams(kinematic_difference="consistent"),
                                  DiscretisationParams(resample_in_place=False)])
def test_equals_full_rebuild_across_smoothing_switch(disc):
    p = BirdParams(disc=disc).with_amplitude(44.0)
    ts = np.linspace(0.105, 0.109, 801)  # the switch is at t/T ~ 0.4279 for every A_sx
    sp = build_wings(ts, p.gait, p.wing, p.disc).smoothing_passes.sum(axis=1)
    t_sw = ts[np.flatnonzero(np.diff(sp))[0]]
    X = _states(4, seed=3)
    ref, fl = FullModel(p), BirdFlier(p)
    for t in t_sw + np.linspace(-1e-5, 4e-5, 11):  # includes t - delta_kin straddling it
        np.testing.assert_allclose(fl.loads(t, X), ref.loads(t, X), rtol=0, atol=ATOL)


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
        f = bird.f(t, X, _u(A, rz), wind=wind, mods=Mods(ms, Is))
        tt = np.broadcast_to(t, (N,))
        for i in range(N):
            p = _params(A[i], rz[i], mass=1.2 * ms[i], I_yy=0.1 * Is[i])
            wx, wz = body_wind(X[i, 3], wind[i])
            xr = X[i] - [wx, wz, 0.0, 0.0]
            L = FullModel(p).loads(tt[i], xr)  # loads at the air-relative velocity
            u, w, q, th = X[i]
            ref = np.array([-q * w - 9.81 * math.sin(th) + L[0] / p.body.mass,
                            q * u + 9.81 * math.cos(th) + L[1] / p.body.mass,
                            L[2] / p.body.I_yy, q])
            np.testing.assert_allclose(f[i], ref, rtol=0, atol=1e-9)


def test_batch_shapes_and_broadcasting(bird):
    X = _states(6, seed=6).reshape(2, 3, 4)
    A = np.radians([41.0, 43.5, 46.0])
    u = np.stack((A, np.full(3, -0.05)), axis=-1)  # (3, 2)
    wind = np.array([[[1.0, -0.5]], [[0.0, 0.3]]])  # (2, 1, 2)
    f = bird.f(0.1, X, u, wind=wind)
    assert f.shape == (2, 3, 4)
    L = bird.loads(np.array([[0.1], [0.2]]), X, u)
    assert L.shape == (2, 3, 3)
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(f[i, j], bird.f(0.1, X[i, j], u[j], wind=wind[i, 0]))
            np.testing.assert_array_equal(L[i, j], bird.loads((0.1, 0.2)[i], X[i, j], u[j]))
    assert bird.f(0.1, X[0, 0]).shape == (4,)
    assert bird.f(0.1, np.empty((0, 4))).shape == (0, 4)
    F, J = bird.f_and_dfdx(0.1, X, u, wind=wind, mods={"mass_scale": [[1.1], [0.9]]})
    assert F.shape == (2, 3, 4) and J.shape == (2, 3, 4, 4)


def test_finite_over_period_for_action_ranges(bird):
    X = _states(32, seed=9, spread=1.0)
    A = np.tile(np.radians(np.linspace(39.5, 47.5, 8)), 4)
    rz = np.repeat(np.linspace(-0.06, -0.04, 4), 8)
    u = np.stack((A, rz), axis=-1)
    for t in np.arange(64) * T / 64:
        f = bird.f(t, X, u, wind=[2.0, -1.0], mods=Mods(1.1, 0.9))
        assert np.all(np.isfinite(f))
    # the pivoted 8x8 solve covers the whole admissible amplitude range
    uu = np.stack((np.radians(np.linspace(1.0, 89.0, 8)), np.full(8, -0.05)), axis=-1)
    for t in np.arange(32) * T / 32:
        assert np.all(np.isfinite(bird.f(t, X[:8], uu)))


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
    ref = FullModel(BirdParams())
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
        np.testing.assert_allclose(f, ref.rhs(X, L), atol=1e-9)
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
    f1 = bird.f(t, X)
    fs = bird.f(t, X, mods=Mods(ms, Is))
    np.testing.assert_allclose(fs[:, :2] - kin[:, :2], (f1[:, :2] - kin[:, :2]) / ms[:, None],
                               rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(fs[:, 2], f1[:, 2] / Is, rtol=1e-13)
    np.testing.assert_array_equal(fs[:, 3], f1[:, 3])
    L = bird.loads(t, X)
    np.testing.assert_allclose((fs - kin)[:, 0], L[:, 0] / (1.2 * ms), rtol=1e-12)
    np.testing.assert_allclose((fs - kin)[:, 2], L[:, 2] / (0.1 * Is), rtol=1e-12)
    # a dict works too, and the scales enter the Jacobian the same way
    np.testing.assert_array_equal(bird.f(t, X, mods={"mass_scale": ms, "inertia_scale": Is}), fs)
    _, J1 = bird.f_and_dfdx(t, X)
    _, Js = bird.f_and_dfdx(t, X, mods=Mods(ms, Is))
    np.testing.assert_allclose(Js[:, 2, :3], J1[:, 2, :3] / Is[:, None], rtol=1e-13)


# ---------------------------------------------------------------------------------------------
# bad inputs, non-finite states
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(x=np.ones((3, 3))), "x"),
    (dict(t=np.nan), "t"),
    (dict(t=np.zeros(4)), "t"),
    (dict(u=[0.0, -0.05]), "A_sx"),
    (dict(u=[math.pi / 2, -0.05]), "A_sx"),
    (dict(u=[-0.1, -0.05]), "A_sx"),
    (dict(u=[43.0, -0.05]), "A_sx"),  # degrees by mistake
    (dict(u=[[0.75, -0.05], [np.inf, -0.05], [0.75, -0.05]]), "A_sx"),
    (dict(u=np.full((4, 2), 0.75)), "u"),
    (dict(u=[0.75]), "u"),
    (dict(u=[0.75, 0.21]), "r_sh_z"),
    (dict(u=[[0.75, -0.05], [0.75, -0.3], [0.75, -0.05]]), "r_sh_z"),
    (dict(u=[0.75, np.nan]), "r_sh_z"),
    (dict(wind=[1.0, 2.0, 3.0]), "wind"),
    (dict(wind=np.zeros((4, 2))), "wind"),
    (dict(wind=[np.nan, 0.0]), "wind"),
    (dict(mods=Mods(mass_scale=0.0)), "mass_scale"),
    (dict(mods=Mods(mass_scale=[1.0, -1.0, 1.0])), "mass_scale"),
    (dict(mods=Mods(inertia_scale=np.nan)), "inertia_scale"),
    (dict(mods=Mods(inertia_scale=np.ones(2))), "inertia_scale"),
    (dict(mods={"mass": 1.0}), "mods"),
])
def test_bad_inputs_raise_value_error_naming_the_argument(bird, kwargs, match):
    args = dict(t=0.1, x=_states(3))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        bird.f(**args)


def test_non_finite_states_give_nan_not_errors(bird):
    X = _states(3, seed=13)
    X[1, 0] = np.nan
    X[2, 3] = np.inf
    f = bird.f(0.1, X)
    assert np.all(np.isfinite(f[0])) and not np.all(np.isfinite(f[1]))
    assert not np.all(np.isfinite(f[2]))
    np.testing.assert_array_equal(f[0], bird.f(0.1, X[0]))


def test_bad_construction():
    with pytest.raises(ValueError, match="n_ll"):
        BirdFlier(BirdParams(disc=DiscretisationParams(n_ll=15)))
    with pytest.raises(ValueError, match="cache_size"):
        BirdFlier(cache_size=0)
    with pytest.raises(ValueError, match="n_grid"):
        BirdFlier(n_grid=0)
    with pytest.raises(TypeError, match="params"):
        BirdFlier(params="default")
    with pytest.raises(ValueError, match="times"):
        BirdFlier().prefetch([0.0, np.nan])


def test_small_cache_eviction_is_safe():
    X = _states(4, seed=12)
    u = _u([41.0, 43.0, 45.0, 47.0], -0.05)
    ref = BirdFlier(n_grid=None)
    small = BirdFlier(n_grid=None, cache_size=4)
    expected = ref.loads(0.1, X, u)
    np.testing.assert_array_equal(small.loads(0.1, X, u), expected)
    small.loads(np.array([0.2, 0.3, 0.0, 0.05]), X)  # refills every slot, 0.1 evicted
    assert 0.1 not in small._tables
    np.testing.assert_array_equal(small.loads(0.1, X, u), expected)
    # a call needing cached and new times keeps the cached ones it needs
    ts = np.array([0.2, 0.3, 0.11, 0.12])
    np.testing.assert_array_equal(small.loads(ts, X, u), ref.loads(ts, X, u))
    with pytest.raises(ValueError, match="cache_size"):
        small.loads(np.linspace(0.0, 0.2, 5), _states(5))


def test_pickle_round_trip(bird):
    b2 = pickle.loads(pickle.dumps(bird))
    assert b2.params == bird.params and b2.n_grid == bird.n_grid
    np.testing.assert_array_equal(b2.f(0.05, X_REF), bird.f(0.05, X_REF))


def test_advance_returns_an_advance_result(bird):
    res = bird.advance([0.0], _states(1, seed=14), None, bird.grid_step, 1)
    assert isinstance(res, AdvanceResult)
