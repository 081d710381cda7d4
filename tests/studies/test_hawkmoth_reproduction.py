"""Reproduction of Hassan & Taha (2019) §4 (hawkmoth) at the tolerances of docs/reproduction.md.

The expensive results (averaged trims, hover orbits, DOP853 references, 10 f orbit) come from
one module-scoped run of :func:`flapenv.reproduce.hawkmoth.analyse_variant` per θ-row variant,
which also checks the JSON layout of ``python -m flapenv.reproduce hawkmoth``.
"""

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from analysis import pullback, rk4, voc_average_two_harmonic, voc_coefficients
from analysis.averaging import ad_brackets
from flapenv.studies import hawkmoth as ha
from flapenv.models import hawkmoth as hm
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams
from flapenv.models.protocol import FlierField
from flapenv.reproduce.common import jsonable
from flapenv.reproduce.hawkmoth import PAPER, analyse_variant

VARIANTS = ("paper", "consistent")


@pytest.fixture(scope="module")
def results():
    """{variant: (data, objects)} from the reproduction (≈ 10 s per variant)."""
    return {name: analyse_variant(name, fast=True) for name in VARIANTS}


# --------------------------------------------------------------------------------------------
# JSON layout
# --------------------------------------------------------------------------------------------


def test_json_keys(results):
    for name in VARIANTS:
        d = json.loads(json.dumps(jsonable(results[name][0])))
        for k in ("U_dagger", "C_L_alpha", "k_L"):
            assert isinstance(d[k], float)
        av = d["averaged"]
        for m in ("exact", "truncated"):
            assert set(av[m]["trim"]) >= {"state", "U_R_over_U_dagger", "U1", "U2"}
            assert np.asarray(av[m]["A"]).shape == (6, 6)
            assert np.asarray(av[m]["eigenvalues"]).shape == (6, 2)  # complex as [re, im]
        assert isinstance(av["A63"], float) and isinstance(av["Ad63"], float)
        sh = d["shooting"]
        assert isinstance(sh["U_R_over_U_dagger"], float) and sh["success"] is True
        assert np.asarray(sh["multipliers"]).shape == (6, 2)
        assert np.asarray(sh["exponents"]).shape == (6, 2)
        assert np.asarray(d["single_body"]["A"]).shape == (3, 3)


# --------------------------------------------------------------------------------------------
# Exact given the spec's choices
# --------------------------------------------------------------------------------------------


def test_reference_values_independent_recomputation(results):
    """C_Lα, k_L, U† recomputed from scratch (quadrature planform integrals), rel. 1e-10."""
    for name in VARIANTS:
        d = results[name][0]
        p = HawkmothParams()
        R, S = p.R, p.S
        cbar = S / R
        lam, gam = p.lam, p.gam
        # QUADPACK with the algebraic end-point weights u^α (1 − u)^β of the beta planform
        alg = lambda a, b: quad(lambda u: 1.0, 0, 1, weight="alg", wvar=(a, b), epsabs=0, epsrel=1e-13)[0]  # noqa: E731
        norm = alg(lam - 1, gam - 1)
        I = lambda m, n: 2 * (cbar / norm) ** n * R ** (m + 1) * alg(m + n * (lam - 1), n * (gam - 1))  # noqa: E731
        AR = R**2 / S
        CLa = math.pi * AR / (1 + math.sqrt((math.pi * AR / (2 * math.pi)) ** 2 + 1))
        m_w = 0.114 * p.m_b
        m_v = p.m_b + m_w
        mp = m_w / (2 * S)
        Ix, Iy = mp * I(2, 1), mp * 0.25 * I(0, 3)
        a = math.radians(30)
        IF = Ix * math.sin(a) ** 2 + (Ix + Iy) * math.cos(a) ** 2
        kL = 1.225 * CLa * I(2, 1) * math.sin(a) * math.cos(a) / (2 * m_v)
        w = 2 * math.pi * 26.3
        Ud = math.sqrt(2 * 9.81 * IF**2 * w**2 / kL)
        assert d["C_L_alpha"] == pytest.approx(CLa, rel=1e-10)
        assert d["k_L"] == pytest.approx(kL, rel=1e-10)
        assert d["U_dagger"] == pytest.approx(Ud, rel=1e-10)
        assert round(d["U_dagger"], 7) == 4.3529e-3 and round(d["C_L_alpha"], 4) == 3.2614


# --------------------------------------------------------------------------------------------
# Averaging
# --------------------------------------------------------------------------------------------


def test_pitch_stiffness_A63(results):
    ex, tr = results["paper"][1]["ex"], results["paper"][1]["tr"]
    assert ex.success and tr.success
    assert ex.A63 < 0 and abs(ex.A63 / PAPER["A63"] - 1) <= 0.30
    assert tr.A63 < 0
    # the consistent θ-row: still stabilising, an order of magnitude larger (spec §3.6)
    exc = results["consistent"][1]["ex"]
    assert exc.A63 < 0 and abs(exc.A63) > 5 * abs(ex.A63)


def test_Ad63_zero_in_paper_variant(results):
    data, objs = results["paper"]
    assert abs(objs["ex"].Ad63) < 1e-9
    # and exactly zero at a trim with exactly zero velocities (paper's convention)
    assert data["averaged"]["exact_paper_gauge"]["Ad63"] == 0.0
    # Consistent θ-row: its wing-weight moment −m_w g D s_a θ is cancelled by the inertial
    # reaction of the freely heaving frame (z̈ = g when the lift vanishes at φ̇ = 0; M13 couples
    # it back): uniform gravity does no internal work in free fall, so A_d63 = 0 here too
    # (the spec's §3.6 "A_d63 ≠ 0" holds for ∂rhs_θ/∂θ only, not for ∂Z_θ̇/∂θ).
    assert abs(results["consistent"][1]["ex"].Ad63) < 1e-9
    p = HawkmothParams(theta_row="consistent", rho=0.0)
    for sig in (1.0, -1.0):
        assert abs(hm.dZdx(np.zeros(6), p, sigma=sig)[5, 2]) < 1e-9


def test_A63_vanishes_with_wing_mass(results):
    for name in VARIANTS:
        lim = results[name][0]["averaged"]["A63_limit_wing_mass"]
        a = [r["A63_retrimmed"] for r in lim]  # m_w × 1, 1/10, 1/100
        assert abs(a[1] / a[0]) < 0.12 and abs(a[2] / a[0]) < 0.012
    lc = results["paper"][0]["averaged"]["A63_limit_C_L_alpha"]  # fixed torque: ∝ C_Lα
    ratio = lc[-1]["A63_fixed_torque"] / lc[0]["A63_fixed_torque"]
    assert ratio == pytest.approx(lc[-1]["C_L_alpha"] / lc[0]["C_L_alpha"], rel=0.05)


def test_heave_subsidence_averaged(results):
    for name in VARIANTS:
        hv = ha.heave_mode(results[name][1]["ex"].eigenvalues)
        assert hv is not None and abs(hv / -4.05 - 1) <= 0.10


def test_averaged_mode_structure(results):
    for name in VARIANTS:
        m = results[name][1]["ex"].modes
        assert m == dict(unstable_oscillatory_pairs=1, stable_oscillatory_pairs=1, stable_real=1,
                         unstable_real=0, structural=1)


def test_exact_average_gauge_invariance(results):
    """Eigenvalues of the exact average do not depend on the phase gauge (U2 = 0 vs 0.07 U†)."""
    for name in VARIANTS:
        av = results[name][0]["averaged"]
        assert av["gauge_eigenvalue_difference"] < 1e-6
        assert av["exact"]["trim"]["U_R_over_U_dagger"] == pytest.approx(
            av["exact_U2_007"]["trim"]["U_R_over_U_dagger"], abs=1e-9)


def test_truncated_lift_balance_and_coefficient(results):
    """Paper variant at θ = 0: ad²Z alone balances the weight at U_R = U† (spec §8.3)."""
    tr = results["paper"][1]["tr"]
    assert tr.U_R_over_U_dagger == pytest.approx(1.0, abs=1e-9)
    U1, U2, w = 1.3, 0.4, 165.0
    exact = voc_coefficients(3)(U1, U2, w)
    assert np.allclose(ha.truncated_coefficients(U1, U2, w, k3=3.0), exact, rtol=1e-14)
    assert not np.allclose(ha.truncated_coefficients(U1, U2, w, k3=31.0)[2], exact[2])


# --------------------------------------------------------------------------------------------
# Exactness of the averaging machinery
# --------------------------------------------------------------------------------------------

X_TEST = np.array([[0, 0.1, 0.05, 0.01, 3.0, 2.0], [0, -0.3, -0.1, -0.05, -0.01, -1.0]])


def _fields():
    return (lambda x, p: hm.Z(x, p), lambda x, p: hm.Y(x, p), lambda x, p: hm.dYdx(x, p))


@pytest.mark.parametrize("row", VARIANTS)
def test_pullback_exact_vs_rk4_flow(row):
    """Default (sharp) sign; flows that stay clear of the stroke reversal, so RK4 in s with
    300 steps is accurate to ~1e-12."""
    p = HawkmothParams(theta_row=row)
    x = X_TEST.copy()
    x[1, 4] = -5.0
    s = np.array([3e-6, -3e-6])
    F = ha.pullback_exact(x, s, p)
    Fr = pullback(*_fields(), x, s[None, :], p, max_ds=1e-8)[0]
    assert np.allclose(F, Fr, rtol=1e-9, atol=1e-9 * np.abs(Fr).max())


@pytest.mark.parametrize("row", VARIANTS)
def test_exact_average_vs_rectangle_rule_for_a_smooth_sign(row):
    """With a gentle sign smoothing the rectangle rule is spectrally accurate: both agree."""
    p = HawkmothParams(theta_row=row, n_smooth=0.05)
    U1, U2 = np.array([1.0, 1.1]) * p.U_dagger, np.array([0.0, 0.2]) * p.U_dagger
    F = ha.averaged_field_exact(X_TEST, U1, U2, p)
    Fr = voc_average_two_harmonic(*_fields(), X_TEST, U1, U2, p.omega, p, n_samples=512)
    assert np.allclose(F, Fr, rtol=1e-10, atol=1e-10 * np.abs(F).max())


def test_exact_average_converged_in_quadrature_order():
    p = HawkmothParams(theta_row="consistent")
    F = ha.averaged_field_exact(X_TEST, p.U_dagger, 0.1 * p.U_dagger, p)
    F2 = ha.averaged_field_exact(X_TEST, p.U_dagger, 0.1 * p.U_dagger, p, order_u=24, order_theta=20)
    assert np.allclose(F, F2, rtol=1e-11, atol=1e-11 * np.abs(F).max())


@pytest.mark.parametrize("row", VARIANTS)
def test_first_bracket_vs_exact_jacobians(row):
    p = HawkmothParams(theta_row=row)
    b = ha.brackets(X_TEST, p, 1)
    ex = (np.einsum("...ij,...j->...i", hm.dZdx(X_TEST, p), hm.Y(X_TEST, p))
          - np.einsum("...ij,...j->...i", hm.dYdx(X_TEST, p), hm.Z(X_TEST, p)))
    assert np.allclose(b[0], hm.Z(X_TEST, p), rtol=1e-13, atol=1e-12)
    assert np.allclose(b[1], ex, rtol=1e-10, atol=1e-10 * np.abs(ex).max())


@pytest.mark.slow
def test_second_bracket_vs_sympy():
    """ad²_Y Z from the jets equals sympy's symbolic bracket (analysis.ad_brackets)."""
    p = HawkmothParams()
    Z, Y, xs = hm.symbolic_fields(p)
    br = ad_brackets(Z, Y, xs, order=2)
    b = ha.brackets(X_TEST, p, 2)
    ref = br[2](X_TEST)
    assert np.allclose(b[2], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("row", VARIANTS)
def test_third_bracket_taylor_consistency(row):
    """F(x, s) − Σ_{k≤3} s^k/k! ad^k Z = O(s⁴): halving s divides the remainder by ≈ 16 (a wrong
    ad³ would leave O(s³), ratio 8). Gentle smoothing so that s lies inside the radius."""
    p = HawkmothParams(theta_row=row, n_smooth=0.05)
    x = X_TEST[:1]
    b = ha.brackets(x, p, 3)[:, 0]
    errs = []
    for s in (4e-6, 2e-6, 1e-6):
        F = ha.pullback_exact(x, np.array([s]), p)[0]
        T = sum(s**k / math.factorial(k) * b[k] for k in range(4))
        errs.append(np.abs(F - T)[3:].max())
    assert 13 < errs[0] / errs[1] < 19 and 13 < errs[1] / errs[2] < 19


# --------------------------------------------------------------------------------------------
# Shooting + Floquet
# --------------------------------------------------------------------------------------------


def test_shooting_U_R_and_negative_lifting(results):
    for name in VARIANTS:
        d, o = results[name]
        assert d["shooting"]["success"]
        UR = d["shooting"]["U_R_over_U_dagger"]
        assert 1.00 <= UR <= 1.12 and UR > o["ex"].U_R_over_U_dagger
        assert d["shooting"]["reference"]["U_R_over_U_dagger"] == pytest.approx(UR, abs=1e-3)


def test_heave_multiplier(results):
    for name in VARIANTS:
        sh = results[name][0]["shooting"]
        for mult in (sh["multipliers"], sh["reference"]["multipliers"]):
            hv = ha.heave_mode(mult, discrete=True)
            assert hv is not None and abs(hv - 0.87) <= 0.02


def test_floquet_mode_structure_and_structural_multiplier(results):
    want = dict(unstable_oscillatory_pairs=1, stable_oscillatory_pairs=1, stable_real=1,
                unstable_real=0, structural=1)
    for name in VARIANTS:
        sh = results[name][0]["shooting"]
        assert sh["modes"] == want and sh["reference"]["modes"] == want
        assert sh["structural_error"] < 1e-6
        assert np.min(np.abs(sh["reference"]["multipliers"] - 1)) < 1e-6


def test_gauge_invariance(results):
    for name in VARIANTS:
        g = results[name][0]["shooting"]["gauge"]
        # adaptive reference: U2 = 0 vs 0.07 U†
        assert g["reference_U_R_difference"] < 1e-6
        assert g["reference_multiplier_difference"] < 1e-6
        # RK4: a time shift by whole grid steps is an exact symmetry of the discrete map
        assert g["rk4_aligned_U_R_difference"] < 1e-6
        assert g["rk4_aligned_multiplier_difference"] < 1e-6


def test_high_frequency_exponents_approach_averaged_eigenvalues(results):
    for name in VARIANTS:
        d, o = results[name]
        hf = d["shooting"]["high_frequency"]
        mu, ex = np.asarray(hf["multipliers"]), np.asarray(hf["exponents"])
        lam = ha.unstable_pair(o["ex"].eigenvalues)
        assert abs(ex[np.argmax(np.abs(mu))] - lam) / abs(lam) < 0.02
        real = np.abs(mu.imag) < 1e-9
        heave = ex[real & (np.abs(mu - 1) > 1e-6)].real
        assert heave.size == 1
        assert heave[0] == pytest.approx(ha.heave_mode(o["ex"].eigenvalues), rel=0.02)
        assert hf["U_R_over_U_dagger"] == pytest.approx(o["ex"].U_R_over_U_dagger, abs=2e-3)


def test_hover_trim_cycle_stays_on_grid():
    tc = ha.hover_trim_cycle()
    p = HawkmothParams()
    assert tc.n_nodes == 480 and tc.inputs["U2"] == 0.0 and tc.name == "hawkmoth"
    assert tc.x.shape == (481, 6) and tc.stm.shape == (481, 6, 6)
    U1 = tc.inputs["U1"]
    # zero action: one RK4 step of the env field per grid node reproduces the stored cycle
    f = FlierField(HawkmothFlier(p), (U1, 0.0)).f
    xs = rk4(f, tc.t[0], tc.x[0], tc.t[-1], 480, None, trajectory=True).xs
    assert np.allclose(xs, tc.x, rtol=0, atol=1e-8 * np.abs(tc.x).max())
    assert np.min(np.abs(tc.multipliers - 1)) < 1e-6
    assert np.all(np.isfinite(tc.floquet_basis()))


# --------------------------------------------------------------------------------------------
# Single body
# --------------------------------------------------------------------------------------------


def test_single_body_exact_zero_pitch_stiffness(results):
    p = HawkmothParams()
    for name in VARIANTS:
        A = np.asarray(results[name][0]["single_body"]["A"])
        assert A[2, 0] == 0.0
        assert A[0].tolist() == [0.0, 0.0, 1.0]
    # heave damping: −(ρ C_Lα I11 c_a² / m_v) ⟨|φ̇|⟩ / 2 with ⟨|φ̇|⟩ = (2/π) Φ_a ω (spec §8.5)
    ca = math.cos(p.alpha_m)
    want = -(p.rho * p.C_La * p.I_mn(1, 1) * ca**2 / p.m_v) * (2 / math.pi) * p.flap_rate_balance / 2
    A = ha.single_body_jacobian(p)
    assert A[1, 1] == pytest.approx(want, rel=1e-3)


def test_sensitivity_rows_structure():
    """The [CHOICE] table: every alternative keeps the qualitative picture; sign_My = +1 flips
    the averaged pitch stiffness (spec §4.4)."""
    p = HawkmothParams()
    labels = [c[0] for c in ha.choice_alternatives(p)]
    assert len(labels) == len(set(labels)) >= 8
    q = dataclasses.replace(p, sign_My=1)
    assert ha.averaged_analysis(q).A63 > 0
