"""Tests of the longitudinal bird model (flapenv.models.bird), spec docs/spec/bird-model.md.

Reference data: ``bird-loads-sample.json`` (loads of the authors' code in parity mode at the state
(16, 0.5, 0.1, 0.01) for t = kT/8 and all intermediate stages at t = 0). It is looked up in
``tests/models/data/``, then ``$FLAPENV_SPEC_DIR``, then ``<repo>/../docs/spec/``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from flapenv.models.bird import (
    AeroParams,
    BirdModel,
    BirdParams,
    BodyParams,
    DiscretisationParams,
    GaitParams,
    JointLaw,
    WingParams,
    fixed_frame_velocities,
    get_model,
)
from flapenv.models.bird.lifting_line import (
    _smooth_triggers,
    build_wings,
    quarter_chord_line,
    resample_smooth,
)

X_REF = np.array([16.0, 0.5, 0.1, 0.01])
T = 0.25


def _sample_path():
    here = Path(__file__).resolve().parent
    cands = [here / "data" / "bird-loads-sample.json"]
    if os.environ.get("FLAPENV_SPEC_DIR"):
        cands.append(Path(os.environ["FLAPENV_SPEC_DIR"]) / "bird-loads-sample.json")
    cands.append(here.parents[2] / "shared" / "spec" / "bird-loads-sample.json")
    for c in cands:
        if c.is_file():
            return c
    return None


@pytest.fixture(scope="module")
def sample():
    path = _sample_path()
    if path is None:
        pytest.skip("bird-loads-sample.json not found (tests/data, $FLAPENV_SPEC_DIR, ../shared)")
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def direct():
    return BirdModel(BirdParams())


@pytest.fixture(scope="module")
def parity():
    return BirdModel(BirdParams.authors_code())


# ---------------------------------------------------------------------------------------------
# reproduction of the authors' code (parity mode)
# ---------------------------------------------------------------------------------------------
def test_parity_loads_match_authors_sample(sample, parity):
    ref = sample["loads"]
    assert len(ref) == 8
    ts = np.array([e["t"] for e in ref])
    xs = np.array([e["state"] for e in ref])
    L = parity.loads(ts, xs)  # batched over 8 distinct times
    want = np.array([[e["Fxprime"], e["Fzprime"], e["My"]] for e in ref])
    assert np.abs(L - want).max() <= 1e-9
    xdot = parity.f(ts, xs)
    assert np.abs(xdot - np.array([e["xdot"] for e in ref])).max() <= 1e-9


def test_parity_stages_at_t0(sample, parity):
    g = sample["geometry_t0"]
    geo = parity.geometry(0.0)
    wing = geo.wing
    for name, val in g["joint_angles_rad"].items():
        assert abs(wing.skeleton.angles[name.replace("(code)", "")] - val) <= 1e-15
    np.testing.assert_allclose(wing.le, g["leading_edge_5pts"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(wing.te, g["trailing_edge_4pts"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(wing.line, g["lifting_line_16pts_right_before_body_offset"],
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(wing.chord, g["chord_16"], rtol=0, atol=1e-14)
    assert abs(wing.dx - g["mean_spacing_dx"]) <= 1e-15
    assert len(wing.merged) == g["merged_points"] == 33
    np.testing.assert_allclose(geo.centres, g["element_centres_merged_16"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(geo.chord, g["chord_centres_16"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(geo.ds, g["ds_16"], rtol=0, atol=1e-14)
    # backward difference amplifies round-off by 1/delta_kin = 4e4
    np.testing.assert_allclose(geo.v_kin, g["v_kin_16"], rtol=0, atol=1e-10)

    d = parity.details(0.0, g["state"])
    np.testing.assert_allclose(d["alpha"][0], g["angle_of_attack_rad_16"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(d["U"][0], g["Uprofile_norm_16"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(d["gamma"][0], g["gamma_16"], rtol=0, atol=1e-11)
    assert int(d["passes"][0]) == g["circulation_iterations"]
    np.testing.assert_allclose(d["loads_body"][0], [g["Fxprime"], g["Fzprime"], g["My"]],
                               rtol=0, atol=1e-9)


def test_direct_vs_parity_default_tolerance_gap(sample, direct, parity):
    """The authors' iteration stops ~1 % short of convergence (spec §8: F_z' up to 0.29 N)."""
    ts = np.arange(8) * T / 8
    x = np.broadcast_to(X_REF, (8, 4))
    dFz = direct.loads(ts, x)[:, 1] - parity.loads(ts, x)[:, 1]
    assert np.all(dFz < 0)  # converged circulation gives more lift (F_z' is downward)
    assert 0.2 < np.abs(dFz).max() < 0.35


# ---------------------------------------------------------------------------------------------
# circulation
# ---------------------------------------------------------------------------------------------
def test_direct_solve_equals_tightly_converged_iteration(direct):
    tight = BirdModel(BirdParams().with_aero(circulation="parity", circulation_tol=1e-13,
                                             circulation_max_passes=10000))
    rng = np.random.default_rng(0)
    ts = rng.uniform(0, T, 6)
    xs = X_REF + rng.normal(0, [2.0, 1.0, 0.5, 0.1], (6, 4))
    for t, x in zip(ts, xs):
        dd, dt_ = direct.details(t, x), tight.details(t, x)
        assert int(dt_["passes"][0]) < 10000
        np.testing.assert_allclose(dt_["gamma"], dd["gamma"], rtol=0, atol=1e-11)
        np.testing.assert_allclose(tight.loads(t, x), direct.loads(t, x), rtol=0, atol=1e-9)


def test_direct_solution_satisfies_lifting_line_equations(direct):
    for t in (0.0, 0.07, 0.125):
        geo = direct.geometry(t)
        d = direct.details(t, X_REF)
        gam = d["gamma"][0]
        rhs = geo.half_ca0 * d["U"][0] * d["alpha"][0]
        np.testing.assert_allclose(geo.system_matrix @ gam, rhs, rtol=0, atol=1e-12)
        # induced velocity of the converged circulation (Biot-Savart with gamma = B Gamma)
        shed = geo.Bmat @ gam
        np.testing.assert_allclose(d["v_induced"][0, :, 0], geo.Gx @ shed, atol=1e-12)
        np.testing.assert_allclose(d["v_induced"][0, :, 1], geo.Gy @ shed, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def random_wings():
    p = BirdParams()
    ts = np.random.default_rng(1).uniform(0.0, 2 * T, 64)
    ts = np.concatenate((ts, T * np.linspace(0.43, 0.57, 8)))  # smoothing window
    return p, ts, build_wings(ts, p.gait, p.wing, p.disc)


def test_bone_lengths_and_frames(random_wings):
    p, ts, wb = random_wings
    sk = wb.skeleton
    w = p.wing
    np.testing.assert_allclose(np.linalg.norm(sk.elbow, axis=1), w.l_arm, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(sk.wrist - sk.elbow, axis=1), w.l_forearm,
                               rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(sk.hand_tip - sk.wrist, axis=1), w.l_hand,
                               rtol=1e-14)
    for R in (sk.R1, sk.R2a, sk.R2b, sk.R4, sk.R3):
        np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                                   atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(sk.feathers, axis=2),
                               np.broadcast_to(w.feather_lengths, (len(ts), 7)), rtol=1e-14)


def test_edges_and_tip(random_wings):
    _, _, wb = random_wings
    np.testing.assert_array_equal(wb.le[:, -1], wb.te[:, -1])  # LE and TE end at the same tip
    np.testing.assert_allclose(wb.line[:, -1], wb.te[:, -1], atol=1e-15)
    assert np.all(wb.chord[:, -1] < 1e-15)  # zero tip chord
    assert np.all(wb.chord[:, :-1] > 0.01)


def test_resampled_edges_keep_end_points_and_satisfy_smoothing(random_wings):
    p, _, wb = random_wings
    np.testing.assert_allclose(wb.le16[:, 0], wb.le[:, 0], atol=1e-16)
    np.testing.assert_allclose(wb.te16[:, 0], wb.te[:, 0], atol=1e-16)
    np.testing.assert_allclose(wb.le16[:, -1], wb.le[:, -1], atol=1e-15)
    assert not _smooth_triggers(wb.le16, p.disc.r_smooth).any()
    assert not _smooth_triggers(wb.te16, p.disc.r_smooth).any()
    assert (wb.smoothing_passes[:, 1] > 1).any()  # the window does trigger smoothing
    assert np.all(wb.smoothing_passes[:, 0] == 1)  # the leading edge never does (spec §6.1)


def test_quarter_chord_and_orthogonality(random_wings):
    _, _, wb = random_wings
    # the line is exactly the 1/4-chord point of its chord segment (the construction is affine)
    np.testing.assert_allclose(wb.line, 0.75 * wb.chord_le + 0.25 * wb.chord_te, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(wb.chat, axis=2), 1.0, atol=1e-14)
    cos = np.einsum("kij,kij->ki", wb.chat, wb.tangent)[:, :-1]
    nrm = np.linalg.norm(wb.normal, axis=2)[:, :-1]
    np.testing.assert_allclose(nrm ** 2 + cos ** 2, 1.0, atol=1e-13)  # n = chat x tangent
    # one relaxed improvement pass: approximately orthogonal (spec §6.3: |n| in [0.952, 1])
    assert np.abs(cos).max() < 0.32
    assert np.median(np.abs(cos)) < 0.1
    assert np.all(wb.line_iterations == 1)
    # equal arc-length spacing of the final line
    seg = np.linalg.norm(np.diff(wb.line, axis=1), axis=2)
    assert np.all(seg <= seg.max(axis=1, keepdims=True) * (1 + 1e-12))
    assert np.all(np.abs(wb.dx - 0.0405) < 0.003)


def test_merged_line_mirror_symmetry(direct):
    for t in (0.0, 0.05, 0.125, 0.2):
        wing = direct.geometry(t).wing
        m = wing.merged
        assert m.shape == (33, 3)
        np.testing.assert_array_equal(m[:, 0], -m[::-1, 0])
        np.testing.assert_array_equal(m[:, 1:], m[::-1, 1:])
        np.testing.assert_array_equal(wing.merged_chord, wing.merged_chord[::-1])
        ch = np.delete(wing.merged_chat, 16, axis=0)  # the gap point carries the right-root chat
        np.testing.assert_array_equal(ch[:, 0], -ch[::-1, 0])
        assert m[16, 0] == 0.0
        # right root and left root 2 b_half apart plus the mirrored root offsets
        assert m[17, 0] == pytest.approx(0.05 + wing.line[0, 0], abs=1e-16)


def test_shape_is_rigid_rotation_of_shoulder_angles():
    """Spec §4.3: changing shoulder angles rotates the whole construction rigidly."""
    pa, pb = BirdParams(), BirdParams().with_amplitude(45.0)
    ts = np.array([0.01, 0.06, 0.11, 0.125, 0.2])
    wa = build_wings(ts, pa.gait, pa.wing, pa.disc)
    wbb = build_wings(ts, pb.gait, pb.wing, pb.disc)
    Q = wbb.skeleton.R1 @ wa.skeleton.R1.transpose(0, 2, 1)
    np.testing.assert_allclose(np.einsum("kij,knj->kni", Q, wa.line), wbb.line, atol=1e-13)
    np.testing.assert_allclose(wa.chord, wbb.chord, atol=1e-13)
    np.testing.assert_array_equal(wa.smoothing_passes, wbb.smoothing_passes)


def test_resampling_analytic_cases():
    S = np.array([[[0, 0, 0], [0.1, 0, 0], [0.5, 0, 0], [1, 0, 0.0]]])
    B, passes = resample_smooth(S, 16, 0.05)
    np.testing.assert_allclose(B[0, :, 0], np.arange(16) / 15, atol=1e-15)
    assert passes[0] == 1
    S = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0.0]]])  # corner at arc length 1
    B, passes = resample_smooth(S, 16, 1e-6)  # radius tiny: no smoothing
    s = np.arange(16) * 2 / 15
    ref = np.where(s[:, None] <= 1, np.c_[s, 0 * s, 0 * s], np.c_[np.ones(16), s - 1, 0 * s])
    np.testing.assert_allclose(B[0], ref, atol=1e-15)
    B, passes = resample_smooth(S, 16, 1.0)  # large radius: smoothing until no corner > |v|/R
    assert passes[0] > 1 and not _smooth_triggers(B, 1.0).any()
    np.testing.assert_array_equal(B[0, [0, -1]], S[0, [0, -1]])


def test_quarter_chord_rectangle():
    x = np.linspace(0, 1, 16)
    le = np.c_[x, 0 * x, 0 * x][None]
    te = np.c_[x, 0 * x, 0.2 + 0 * x][None]
    line, A, Bt, P, it = quarter_chord_line(le, te)
    np.testing.assert_allclose(line[0], np.c_[x, 0 * x, 0.05 + 0 * x], atol=1e-15)
    np.testing.assert_allclose(Bt[0] - A[0], np.tile([0, 0, 0.2], (16, 1)), atol=1e-15)


def test_in_place_resampling_effect_is_small():
    """Spec §6.1: a clean resample in passes >= 2 changes loads by ~0.01 N, <= 0.001 N m."""
    clean = BirdModel(dataclasses.replace(
        BirdParams.authors_code(), disc=DiscretisationParams(resample_in_place=False)))
    parity = BirdModel(BirdParams.authors_code())
    ts = T * np.linspace(0.44, 0.56, 7)
    x = np.broadcast_to(X_REF, (7, 4))
    d = np.abs(clean.loads(ts, x) - parity.loads(ts, x))
    assert d[:, :2].max() <= 0.011 and d[:, 2].max() <= 0.001  # measured 0.0105 N, 8.3e-4 N m
    assert d.max() > 0  # the option does change something in the window


def test_kinematic_velocity_is_derivative_of_centres(direct):
    for t in (0.0, 0.04, 0.1, 0.2):
        h = 1e-6
        cp = direct.geometry(t + h).centres
        cm = direct.geometry(t - h).centres
        v = direct.geometry(t).v_kin
        # first-order difference over 2.5e-5 s: O(delta * |C''|) ~ 0.01 m/s
        assert np.abs(v - (cp - cm) / (2 * h)).max() < 0.05
        assert np.abs(v).max() > 1.0


# ---------------------------------------------------------------------------------------------
# loads and vector field
# ---------------------------------------------------------------------------------------------
def test_loads_continuous_in_time_and_state(direct):
    rng = np.random.default_rng(2)
    ts = rng.uniform(0, T, 100)
    dt = 1e-7
    x = np.broadcast_to(X_REF, (100, 4))
    dL = np.abs(direct.loads(ts + dt, x) - direct.loads(ts, x))
    assert dL.max() < 1e-3  # |dL/dt| ~ 1e2..1e3 N/s
    dx = np.array([1e-7, 1e-7, 1e-7, 0.0])
    dL = np.abs(direct.loads(ts, x + dx) - direct.loads(ts, x))
    assert dL.max() < 1e-5


def test_loads_independent_of_theta_and_symmetric(direct):
    x1 = np.array([15.0, 1.0, 0.3, -0.4])
    x2 = x1.copy()
    x2[3] = 0.9
    np.testing.assert_array_equal(direct.loads(0.03, x1), direct.loads(0.03, x2))
    d = direct.details(0.03, x1)
    assert abs(d["Fx_w"][0]) < 1e-13  # spanwise force cancels between the wings


def test_body_equations(direct):
    rng = np.random.default_rng(3)
    xs = X_REF + rng.normal(0, [2.0, 1.0, 0.5, 0.3], (10, 4))
    ts = rng.uniform(0, T, 10)
    L = direct.loads(ts, xs)
    f = direct.f(ts, xs)
    u, w, q, th = xs.T
    b = BodyParams()
    np.testing.assert_allclose(f[:, 0], -q * w - b.g * np.sin(th) + L[:, 0] / b.mass, atol=1e-12)
    np.testing.assert_allclose(f[:, 1], q * u + b.g * np.cos(th) + L[:, 1] / b.mass, atol=1e-12)
    np.testing.assert_allclose(f[:, 2], L[:, 2] / b.I_yy, atol=1e-12)
    np.testing.assert_array_equal(f[:, 3], q)


def test_moment_transfer_with_shoulder_offset():
    """At q = 0 the flow does not depend on the shoulder position: M_y' shifts by dr F_z'."""
    a = BirdModel(BirdParams())
    b = BirdModel(BirdParams().with_stability_margin(-0.30))
    x = np.array([16.0, 0.5, 0.0, 0.0])
    for t in (0.0, 0.1, 0.2):
        La, Lb = a.loads(t, x), b.loads(t, x)
        np.testing.assert_allclose(Lb[:2], La[:2], atol=1e-12)
        dr = b.params.r_sh_z - a.params.r_sh_z
        assert Lb[2] == pytest.approx(La[2] + dr * La[1], abs=1e-12)


def test_batched_equals_loop(direct, parity):
    rng = np.random.default_rng(4)
    xs = X_REF + rng.normal(0, [2.0, 1.0, 0.5, 0.3], (3, 5, 4))
    ts = rng.choice(np.linspace(0, T, 7), size=(3, 5))  # repeated and distinct times
    for model in (direct, parity):
        f = model.f(ts, xs)
        J = model.dfdx(ts, xs)
        assert f.shape == (3, 5, 4) and J.shape == (3, 5, 4, 4)
        for i in np.ndindex(3, 5):
            np.testing.assert_allclose(f[i], model.f(float(ts[i]), xs[i]), rtol=0, atol=1e-12)
            np.testing.assert_allclose(J[i], model.dfdx(float(ts[i]), xs[i]), rtol=0,
                                       atol=1e-10)
        # exact load derivatives; many states at two instants (grouped path)
        _, dL = model.load_derivatives(ts, xs)
        for i in np.ndindex(3, 5):
            np.testing.assert_array_equal(dL[i], model.load_derivatives(float(ts[i]), xs[i])[1])
        t2 = np.where(np.arange(15).reshape(3, 5) % 2 == 0, 0.01, 0.2)
        L2 = model.loads(t2, xs)
        for i in np.ndindex(3, 5):
            np.testing.assert_allclose(L2[i], model.loads(float(t2[i]), xs[i]), rtol=0,
                                       atol=1e-12)
    # scalar t broadcast over a batch, and t of shape (5,) broadcast against (3, 5)
    np.testing.assert_allclose(direct.f(0.1, xs)[1, 2], direct.f(0.1, xs[1, 2]), atol=1e-12)
    t5 = np.linspace(0, T, 5)
    np.testing.assert_allclose(direct.f(t5, xs)[2, 3], direct.f(t5[3], xs[2, 3]), atol=1e-12)


def test_pickle_round_trip(direct):
    import pickle

    m = pickle.loads(pickle.dumps(direct))
    assert m.params == direct.params
    np.testing.assert_array_equal(m.f(0.05, X_REF), direct.f(0.05, X_REF))


def test_prefetch_matches_on_demand():
    p = BirdParams().with_amplitude(43.0)
    a, b = BirdModel(p), BirdModel(p)
    a.clear_cache()
    ts = np.linspace(0, T, 9)
    La = np.array([a.loads(t, X_REF) for t in ts])  # one frame at a time
    b.clear_cache()
    assert b.prefetch(ts) == 9
    assert b.prefetch(ts) == 0
    Lb = b.loads(ts, np.broadcast_to(X_REF, (9, 4)))
    np.testing.assert_allclose(Lb, La, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Jacobian
# ---------------------------------------------------------------------------------------------
def _fd_jacobian(model, t, x, h=1e-6):
    J = np.empty(x.shape[:-1] + (4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h * (1.0 + np.abs(x[..., j]).max())
        J[..., :, j] = (model.f(t, x + e) - model.f(t, x - e)) / (2 * e[j])
    return J


def test_analytic_jacobian_vs_central_differences(direct):
    rng = np.random.default_rng(5)
    xs = X_REF + rng.normal(0, [2.0, 1.0, 0.5, 0.5], (6, 4))
    for t in (0.0, 0.06, 0.12, 0.19):
        J = direct.dfdx(t, xs)
        Jfd = _fd_jacobian(direct, t, xs)
        scale = np.abs(J).max()
        assert np.abs(J - Jfd).max() <= 1e-7 * scale
        assert np.abs(direct.dfdx(t, xs, mode="central") - J).max() <= 1e-7 * scale
        f, J2 = direct.f_and_dfdx(t, xs)
        np.testing.assert_array_equal(J2, J)
        np.testing.assert_array_equal(f, direct.f(t, xs))
    th = xs[:, 3]
    np.testing.assert_allclose(J[:, 1, 3], -9.81 * np.sin(th), atol=1e-15)  # not + (paper typo)
    np.testing.assert_allclose(J[:, 0, 3], -9.81 * np.cos(th), atol=1e-15)
    np.testing.assert_array_equal(J[:, 3], np.broadcast_to([0.0, 0.0, 1.0, 0.0], (6, 4)))


def test_jacobian_parity_modes(parity):
    x = X_REF
    for t in (0.0, 0.1):
        Jp = parity.dfdx(t, x)  # authors' relative forward differences (params default)
        Ja = parity.dfdx(t, x, mode="analytic")  # exact at the fixed pass count
        Jc = _fd_jacobian(parity, t, x)
        assert np.abs(Ja - Jc).max() <= 1e-6 * np.abs(Ja).max()
        # forward differences with relative step 1e-3: first-order truncation error
        assert np.abs(Jp - Ja).max() <= 1e-2 * np.abs(Ja).max()
    with pytest.raises(ValueError, match="q"):
        parity.dfdx(0.0, [16.0, 0.5, 0.0, 0.0])


def test_uniform_interface():
    from flapenv.models import bird as B
    from flapenv.models.protocol import Flier, FlierField

    p = BirdParams()
    m = get_model(p)
    assert get_model(p) is m and get_model(m) is m
    assert isinstance(m, Flier)
    x = np.array([[16.0, 0.5, 0.1, 0.01], [17.0, 0.0, -0.1, 0.05]])
    field = FlierField(m)
    np.testing.assert_array_equal(field.f(0.02, x), m.f(0.02, x))
    np.testing.assert_array_equal(FlierField().f(0.02, x, m), m.f(0.02, x))
    np.testing.assert_array_equal(field.dfdx(0.02, x, m), m.dfdx(0.02, x))
    np.testing.assert_array_equal(m.f(0.02, x, m.u_nominal), m.f(0.02, x))
    with pytest.warns(DeprecationWarning, match="FlierField"):
        vector_field = B.vector_field
    np.testing.assert_array_equal(vector_field(0.02, x, p), m.f(0.02, x))
    U, W = fixed_frame_velocities(x)
    np.testing.assert_allclose(U, x[:, 0] * np.cos(x[:, 3]) + x[:, 1] * np.sin(x[:, 3]))
    np.testing.assert_allclose(np.hypot(U, W), np.hypot(x[:, 0], x[:, 1]))
    U0, W0 = m.fixed_frame_velocities([10.0, 2.0, 0.0, 0.0])
    assert (U0, W0) == (10.0, -2.0)  # w > 0 (down) is a descent


# ---------------------------------------------------------------------------------------------
# parameters and input validation
# ---------------------------------------------------------------------------------------------
def test_parameter_defaults_and_helpers():
    p = BirdParams()
    assert p.amplitude_deg == pytest.approx(42.0)
    assert p.SM == pytest.approx(-0.25) and p.stability_margin == p.SM
    assert p.period == 0.25
    q = p.with_amplitude(43.47)
    assert q.amplitude_deg == pytest.approx(43.47)
    assert q.gait.shoulder_y == p.gait.shoulder_y and q.gait.shoulder_z.phase == math.pi
    assert p.with_stability_margin(-0.175).r_sh_z == pytest.approx(-0.035)
    assert hash(p) == hash(BirdParams()) and p == BirdParams()
    g = dataclasses.replace(p.gait, shoulder_z=JointLaw.from_degrees(0, 44, 180))
    assert g.amplitude_deg == pytest.approx(44.0)
    assert p.with_aero(circulation="parity").aero.circulation == "parity"


@pytest.mark.parametrize("factory, field", [
    (lambda: BodyParams(mass=0.0), "mass"),
    (lambda: BodyParams(I_yy=-1.0), "I_yy"),
    (lambda: WingParams(l_hand=0.0), "l_hand"),
    (lambda: WingParams(feather_lengths=(0.1,) * 6), "feather_lengths"),
    (lambda: GaitParams(frequency=-4.0), "frequency"),
    (lambda: JointLaw(q0=float("nan")), "q0"),
    (lambda: DiscretisationParams(n_ll=2), "n_ll"),
    (lambda: DiscretisationParams(delta_kin=0.0), "delta_kin"),
    (lambda: DiscretisationParams(kinematic_difference="central"), "kinematic_difference"),
    (lambda: AeroParams(circulation="iterative"), "circulation"),
    (lambda: AeroParams(circulation_tol=0.0), "circulation_tol"),
    (lambda: AeroParams(circulation_max_passes=0), "circulation_max_passes"),
    (lambda: AeroParams(jacobian="exact"), "jacobian"),
    (lambda: AeroParams(relaxation=1.5), "relaxation"),
    (lambda: BirdParams(c_ref=0.0), "c_ref"),
])
def test_bad_parameters_raise_value_error(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


def test_bad_types_and_inputs(direct):
    with pytest.raises(TypeError, match="body"):
        BirdParams(body=1.2)
    with pytest.raises(TypeError, match="mass"):
        BodyParams(mass="1.2")
    with pytest.raises(TypeError):
        get_model("bird")
    with pytest.raises(ValueError, match="x"):
        direct.f(0.0, [16.0, 0.5, 0.1])
    with pytest.raises(ValueError, match="t"):
        direct.f(np.zeros(3), np.zeros((2, 4)) + X_REF)
    with pytest.raises(ValueError, match="t"):
        direct.f(float("nan"), X_REF)
    with pytest.raises(ValueError, match="mode"):
        direct.dfdx(0.0, X_REF, mode="forward")


def test_consistent_kinematic_difference_removes_smoothing_spike():
    """At a smoothing switch the backward difference spans a geometry jump (v_kin spike)."""
    ts = T * np.linspace(0.4275, 0.4285, 401)
    x = np.broadcast_to(X_REF, (len(ts), 4))
    spikes = {}
    for kd in ("backward", "consistent"):
        m = BirdModel(BirdParams(disc=DiscretisationParams(kinematic_difference=kd)))
        L = m.loads(ts, x)
        spikes[kd] = np.abs(np.diff(L, axis=0)).max()
    assert spikes["backward"] > 10.0  # tens of newtons inside the 25 us window
    assert spikes["consistent"] < 0.5
