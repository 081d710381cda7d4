"""Tests of the three-DOF hawkmoth model (spec docs/spec/hawkmoth-model.md, §11 list)."""

import dataclasses
import math
from decimal import Decimal

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from flapenv.models import hawkmoth as hm
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams
from flapenv.models.protocol import Mods

P_PAPER = HawkmothParams()
P_CONS = HawkmothParams(theta_row="consistent")
P_ALT = HawkmothParams(wing_mass_fraction=0.057)


def agrees_printed(value, printed):
    """|value - printed| within half a unit of the printed last digit."""
    d = Decimal(printed)
    half_ulp = 0.5 * 10.0 ** d.as_tuple().exponent
    return abs(value - float(d)) <= half_ulp * (1 + 1e-9)


def random_states(rng, n, phid_scale=150.0):
    x = np.empty((n, 6))
    x[:, 0] = rng.normal(0, 0.01, n)
    x[:, 1] = rng.uniform(-1.2, 1.2, n)
    x[:, 2] = rng.uniform(-0.5, 0.5, n)
    x[:, 3] = rng.normal(0, 0.3, n)
    x[:, 4] = rng.uniform(-phid_scale, phid_scale, n)
    x[:, 5] = rng.normal(0, 10.0, n)
    return x


# --------------------------------------------------------------------------------------------
# Planform, mass properties, reference values (spec §5, §6, §7)
# --------------------------------------------------------------------------------------------

SPEC_IMN = {
    (0, 1): "1.8956e-3", (1, 1): "4.3288e-5", (2, 1): "1.4073e-6", (3, 1): "5.2569e-8",
    (0, 2): "3.6348e-5", (1, 2): "7.1730e-7", (2, 2): "2.1826e-8", (0, 3): "7.3484e-7",
    (1, 3): "1.2231e-8",
}


@pytest.mark.parametrize("mn", sorted(SPEC_IMN))
def test_Imn_closed_form_vs_quadrature_and_spec_table(mn):
    m, n = mn
    p = P_PAPER
    closed = p.I_mn(m, n)
    quadv, _ = quad(lambda r: 2 * r**m * p.chord(r) ** n, 0, p.R, epsabs=0, epsrel=1e-13, limit=500)
    assert abs(quadv / closed - 1) < 1e-10
    assert agrees_printed(closed, SPEC_IMN[mn])


def test_planform_matches_documented_radius_moments():
    # I_k1 = 2 S R^k r_k^k (paper App. D): the beta planform reproduces S, r1_hat, r2_hat.
    p = P_PAPER
    assert p.I_mn(0, 1) == pytest.approx(2 * p.S, rel=1e-12)
    assert p.I_mn(1, 1) == pytest.approx(2 * p.S * p.R * p.r1_hat, rel=1e-12)
    assert p.I_mn(2, 1) == pytest.approx(2 * p.S * p.R**2 * p.r2_hat**2, rel=1e-12)
    assert agrees_printed(p.lam, "0.88174") and agrees_printed(p.gam, "1.12222")
    assert agrees_printed(p.B_planform, "1.02006")
    assert agrees_printed(p.I_mn(3, 1) / p.I_mn(2, 1) * 1e3, "37.35")  # centre of pressure, mm


def test_derived_values_vs_spec_table():
    p, a = P_PAPER, P_ALT
    assert agrees_printed(p.AR, "2.842")
    assert agrees_printed(p.C_La, "3.2614")
    assert agrees_printed(p.A_lift, "1.631")
    assert agrees_printed(p.m_w, "1.8787e-4") and agrees_printed(a.m_w, "9.394e-5")
    assert agrees_printed(p.m_v, "1.8359e-3") and agrees_printed(a.m_v, "1.7419e-3")
    assert agrees_printed(p.m_prime, "0.09911") and agrees_printed(a.m_prime, "0.04955")
    assert agrees_printed(p.I_x, "1.3948e-7")
    assert agrees_printed(p.I_y, "1.8207e-8")
    assert agrees_printed(p.I_z, "1.5769e-7")
    assert agrees_printed(p.I_F, "1.5314e-7") and agrees_printed(a.I_F, "7.657e-8")
    assert agrees_printed(p.r_cg * 1e3, "22.836")
    assert agrees_printed(p.D * 1e3, "9.131")
    assert agrees_printed(p.k_hinge * 1e3, "18.262")
    assert agrees_printed(p.k_L, "6.6308e-4") and agrees_printed(a.k_L, "6.9884e-4")
    assert agrees_printed(p.U_dagger, "4.3529e-3") and agrees_printed(a.U_dagger, "2.1201e-3")
    assert agrees_printed(p.flap_rate_balance, "172.0") and agrees_printed(a.flap_rate_balance, "167.6")
    assert agrees_printed(p.n, "36.48")
    assert agrees_printed(p.omega, "165.248") and agrees_printed(p.period * 1e3, "38.023")
    # U† = I_F ω √(2g/k_L) (spec §7.2)
    assert p.U_dagger / (p.I_F * p.omega) == pytest.approx(math.sqrt(2 * p.g / p.k_L), rel=1e-14)


# --------------------------------------------------------------------------------------------
# The sympy derivation vs the spec's printed expressions (spec §2.3, §3.2–3.5, §4.2–4.4)
# --------------------------------------------------------------------------------------------


def spec_expressions(d):
    """The spec's expressions, transcribed, in the derivation's symbols (beta_b = 0)."""
    sp = d.sp
    z, phi, th, w, phd, thd = d.x
    s = d.sigma
    P = d.params
    m_v, m_w, D, r_cg = P["m_v"], P["m_w"], P["D"], P["r_cg"]
    I_x, I_y, I_z, I_yb, g = P["I_x"], P["I_y"], P["I_z"], P["I_yb"], P["g"]
    sa, ca, rho, CLa, k, sMy = P["s_a"], P["c_a"], P["rho"], P["C_La"], P["k"], P["s_My"]
    I = lambda m, n: P[f"I_{m}{n}"]  # noqa: E731
    sf, cf, st, ct = sp.sin(phi), sp.cos(phi), sp.sin(th), sp.cos(th)
    out = {}
    out["rho_z"] = D * ca * s * cf * st - r_cg * sf * st + D * sa * ct
    out["M"] = sp.Matrix([
        [m_v, -m_w * st * (D * ca * s * sf + r_cg * cf),
         m_w * (ct * (D * ca * s * cf - r_cg * sf) - D * sa * st)],
        [-m_w * st * (D * ca * s * sf + r_cg * cf), I_x * sa**2 + I_z * ca**2, I_y * sa * ca * s * sf],
        [m_w * (ct * (D * ca * s * cf - r_cg * sf) - D * sa * st), I_y * sa * ca * s * sf,
         I_yb + I_y * cf**2 + (I_x * ca**2 + I_z * sa**2) * sf**2],
    ])
    out["f_c"] = sp.Matrix([
        m_w * (-D * ca * s * (phd**2 + thd**2) * cf * st - 2 * D * ca * s * phd * thd * sf * ct
               - D * sa * thd**2 * ct + r_cg * (phd**2 + thd**2) * sf * st - 2 * r_cg * phd * thd * cf * ct),
        sp.Rational(1, 2) * thd**2 * sp.sin(2 * phi) * (I_y * ca**2 - I_x),
        phd * cf * (2 * thd * sf * (I_x - I_y * ca**2) + I_y * sa * ca * s * phd),
    ])
    out["Q_grav"] = sp.Matrix([
        m_v * g,
        -m_w * g * st * (D * ca * s * sf + r_cg * cf),
        m_w * g * (ct * (D * ca * s * cf - r_cg * sf) - D * sa * st),
    ])
    B0 = -w * (ca * s * cf * st + sa * ct)
    B1 = ca * s * phd + sa * thd * sf
    C0 = w * (ca * s * ct - sa * cf * st)
    C1 = sa * phd - ca * s * thd * sf
    wy = thd * cf
    A2 = sa * s * phd**2 - ca * phd * thd * sf
    A1 = phd * w * (ca * ct - 2 * sa * s * cf * st)
    r = d.r
    out["V_x"], out["V_z"], out["omega_y"], out["VVz_lin"] = B0 + r * B1, C0 + r * C1, wy, r**2 * A2 + r * A1
    K = lambda m: k * I(m, 1) - I(m, 2) / 4  # noqa: E731
    L = lambda m: sp.Rational(3, 4) * I(m, 2) - k * I(m, 1)  # noqa: E731
    J = lambda m: k**2 * I(m, 1) - k * I(m, 2) + sp.Rational(3, 16) * I(m, 3)  # noqa: E731
    Fx = sp.pi * rho * wy * (C0 * K(0) + C1 * K(1))
    Fz = -rho * CLa / 2 * (I(2, 1) * A2 + I(1, 1) * A1) - sp.pi * rho * wy * (B0 * K(0) + B1 * K(1))
    Mx = -rho * CLa / 2 * (I(3, 1) * A2 + I(2, 1) * A1) - sp.pi * rho * wy * (B0 * K(1) + B1 * K(2))
    Mz = -sp.pi * rho * wy * (C0 * K(1) + C1 * K(2))
    My = sMy * (-rho * CLa / 2 * (L(2) * A2 + L(1) * A1) + sp.pi * rho * wy * (B0 * J(0) + B1 * J(1)))
    out["loads"] = {"F_x": Fx, "F_z": Fz, "M_x": Mx, "M_y": My, "M_z": Mz}
    out["Q_aero"] = sp.Matrix([
        -Fx * (ca * s * cf * st + sa * ct) + Fz * (ca * s * ct - sa * cf * st),
        sa * Mx - ca * s * Mz,
        -ca * s * sf * Mx + cf * My - sa * sf * Mz,
    ])
    return out


def _compare(d, mine, spec, n=12, seed=0, sigma_values=(1.0, -1.0)):
    """Evaluate both expression lists at random points (consistent s_a, c_a, I_z, beta_b = 0)."""
    sp = d.sp
    P = d.params
    syms = list(d.x) + [d.sigma, d.r] + [P[k] for k in sorted(P)]
    fm = sp.lambdify(syms, list(mine), modules="numpy")
    fs = sp.lambdify(syms, list(spec), modules="numpy")
    rng = np.random.default_rng(seed)
    for _ in range(n):
        vals = {k: rng.uniform(0.3, 2.0) for k in sorted(P)}
        alpha = rng.uniform(0.1, 1.4)
        vals.update(s_a=math.sin(alpha), c_a=math.cos(alpha), beta_b=0.0, s_My=rng.choice([-1.0, 1.0]))
        vals.update(kap_th=1.0, kap_D=1.0)  # the spec's expressions are the physical model (κ = 1)
        vals["I_z"] = vals["I_x"] + vals["I_y"]
        xs = list(rng.uniform(-2, 2, 6))
        for sig in sigma_values:
            args = xs + [sig, rng.uniform(0.1, 1.0)] + [vals[k] for k in sorted(P)]
            a, b = np.array(fm(*args), float), np.array(fs(*args), float)
            assert np.allclose(a, b, rtol=1e-11, atol=1e-11 * np.max(np.abs(b))), (a, b)


@pytest.fixture(scope="module")
def deriv():
    return hm.symbolic_derivation()


def test_derivation_is_affine_in_sigma(deriv):
    sp = deriv.sp
    for e in list(deriv.M) + list(deriv.f_c) + list(deriv.Q_grav) + list(deriv.Q_aero) + [deriv.T, deriv.V]:
        assert sp.degree(sp.expand(e), deriv.sigma) <= 1


def test_derivation_matches_spec_M_fc_Qgrav_rhoz(deriv):
    spec = spec_expressions(deriv)
    _compare(deriv, [deriv.rho_z], [spec["rho_z"]])
    _compare(deriv, list(deriv.M), list(spec["M"]))
    _compare(deriv, list(deriv.f_c), list(spec["f_c"]))
    _compare(deriv, list(deriv.Q_grav), list(spec["Q_grav"]))


def test_derivation_matches_spec_kinematics_and_aero(deriv):
    spec = spec_expressions(deriv)
    _compare(deriv, [deriv.V_x, deriv.V_z, deriv.omega_y, deriv.VVz_lin],
             [spec["V_x"], spec["V_z"], spec["omega_y"], spec["VVz_lin"]])
    names = ("F_x", "F_z", "M_x", "M_y", "M_z")
    _compare(deriv, [deriv.loads[k] for k in names], [spec["loads"][k] for k in names])
    _compare(deriv, list(deriv.Q_aero), list(spec["Q_aero"]))


def test_flap_torque_enters_phi_equation_only(deriv):
    sp = deriv.sp
    P = deriv.params
    a = sp.Symbol("a")
    q = deriv.Q_torque.xreplace({P["s_a"]: sp.sin(a), P["c_a"]: sp.cos(a)})
    assert [sp.simplify(e) for e in q] == [0, 1, 0]


def test_wing_angular_velocity_matches_rotation_kinematics(deriv):
    # Poisson: [omega x] = -dC/dt C^T for C = C_wI (eta constant), vs the addition theorem used.
    sp = deriv.sp
    z, phi, th, w, phd, thd = deriv.x
    C = deriv.C_wI_eta
    Cdot = C.diff(phi) * phd + C.diff(th) * thd
    S = -Cdot * C.T
    om_poisson = sp.Matrix([S[2, 1], S[0, 2], S[1, 0]])
    P = deriv.params
    args = [phi, th, phd, thd, deriv.eta, P["beta_b"], P["s_a"], P["c_a"], deriv.sigma]
    f1 = sp.lambdify(args, list(om_poisson))
    f2 = sp.lambdify(args, list(deriv.omega_w))
    rng = np.random.default_rng(1)
    for _ in range(10):
        alpha = rng.uniform(0.1, 1.4)
        for sig, eta in ((1.0, alpha), (-1.0, math.pi - alpha)):
            a = [*rng.uniform(-2, 2, 4), eta, rng.uniform(-0.5, 0.5), math.sin(alpha), math.cos(alpha), sig]
            assert np.allclose(f1(*a), f2(*a), rtol=1e-12, atol=1e-12)


def test_linearised_VVz_is_first_order_exact():
    # spec §4.3: r^2 A2 + r A1 is the first-order Taylor polynomial of |V| V_z in (w, theta_dot).
    rng = np.random.default_rng(2)
    for _ in range(5):
        phid = rng.uniform(50, 200) * rng.choice([-1, 1])
        x0 = np.array([0.0, rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), 0.0, phid, 0.0])
        sig = np.sign(x0[4])
        r = rng.uniform(0.005, 0.05)
        dirn = np.array([0, 0, 0, rng.normal(), 0, rng.normal() * 50])
        errs = []
        for h in (1e-2, 5e-3, 2.5e-3):
            s = hm.section_kinematics(x0 + h * dirn, r, P_PAPER, sigma=sig)
            errs.append(abs(float(s["VVz"]) - float(s["VVz_lin"])))
        s0 = hm.section_kinematics(x0, r, P_PAPER, sigma=sig)
        assert abs(float(s0["VVz"]) - float(s0["VVz_lin"])) < 1e-12 * abs(float(s0["VVz"]))
        assert 3.6 < errs[0] / errs[1] < 4.4 and 3.6 < errs[1] / errs[2] < 4.4  # O(h^2)


# --------------------------------------------------------------------------------------------
# Structure: mass matrix, energy, lift balance, pitch stiffness (spec §3.6, §11)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [P_CONS, dataclasses.replace(P_CONS, wing_mass_fraction=0.057)])
def test_consistent_mass_matrix_spd(p):
    rng = np.random.default_rng(3)
    x = random_states(rng, 200)
    x[:, 1] = rng.uniform(-math.pi, math.pi, 200)
    x[:, 2] = rng.uniform(-math.pi, math.pi, 200)
    for sig in (1.0, -1.0):
        M, _ = hm.eom(x, p, sigma=sig)
        assert np.allclose(M, np.swapaxes(M, -1, -2), rtol=0, atol=1e-15 * np.abs(M).max())
        np.linalg.cholesky(M)  # raises unless positive definite
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_paper_variant_theta_row_structure():
    M, _ = hm.eom(random_states(np.random.default_rng(4), 20), P_PAPER)
    assert np.all(M[:, 2, :2] == 0) and np.allclose(M[:, 2, 2], P_PAPER.I_yb)


def test_pitch_stiffness_of_the_drift_at_rest():
    # spec §3.6 / §8.4: "paper" A_d63 = 0 at zero velocities; consistent theta-row: wing weight
    # gives d rhs_theta / d theta = -m_w g D s_a at phi = theta = 0.
    x = np.zeros(6)
    for phi in (-0.7, 0.0, 0.3):
        x[1] = phi
        assert hm.dZdx(x, P_PAPER)[5, 2] == 0.0
    h = 1e-6
    for sig in (1.0, -1.0):
        xp, xm = np.zeros(6), np.zeros(6)
        xp[2], xm[2] = h, -h
        k = (hm.eom(xp, P_CONS, sigma=sig)[1][2] - hm.eom(xm, P_CONS, sigma=sig)[1][2]) / (2 * h)
        p = P_CONS
        assert k == pytest.approx(-p.m_w * p.g * p.D * math.sin(p.alpha_m), rel=1e-8)


def test_energy_conserved_consistent_frozen_sigma():
    p = dataclasses.replace(P_CONS, rho=0.0)  # aerodynamics off
    x0 = np.array([0.0, 0.2, 0.15, 0.05, 80.0, 6.0])
    for sig in (1.0, -1.0):
        sol = solve_ivp(lambda t, x: hm.f_tau(x, 0.0, p, sigma=sig), (0.0, 0.03), x0,
                        method="DOP853", rtol=1e-10, atol=1e-12, dense_output=False,
                        t_eval=np.linspace(0, 0.03, 31))
        assert sol.success
        E = hm.energy(sol.y.T, p, sigma=sig)
        M, _ = hm.eom(sol.y.T, p, sigma=sig)
        v = sol.y.T[:, 3:]
        T = 0.5 * np.einsum("ni,nij,nj->n", v, M, v)
        scale = np.max(np.abs(T))
        assert np.max(np.abs(E - E[0])) / scale < 1e-8
        assert np.ptp(sol.y[2]) > 1e-3 and np.ptp(sol.y[3]) > 1e-3  # the body did move


def test_U_dagger_lift_balance():
    # spec §11.4: flap equation alone (body locked, aerodynamic drag on phi removed), U = U†:
    # mean vertical aerodynamic force = m_v g.
    p = P_PAPER
    M22 = hm.eom(np.zeros(6), p)[0][1, 1]

    def rhs(t, y):
        return [y[1], float(hm.torque(t, p.U_dagger, 0.0, p.omega)) / M22]

    T = p.period
    sol = solve_ivp(rhs, (0, T), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    t = np.linspace(0, T, 4000, endpoint=False)
    phi, phid = sol.sol(t)
    x = np.zeros((t.size, 6))
    x[:, 1], x[:, 4] = phi, phid
    lift = -hm.generalized_aero_forces(x, p)[:, 0]
    assert abs(lift.mean() / (p.m_v * p.g) - 1) < 1e-3


# --------------------------------------------------------------------------------------------
# Jacobians, batching, single-body model
# --------------------------------------------------------------------------------------------

SCALES = np.array([0.01, 0.1, 0.1, 0.1, 1.0, 1.0])


def fd_jac(fun, x, scales, h=1e-6):
    J = np.empty(x.shape + (x.shape[-1],))
    for j in range(x.shape[-1]):
        e = np.zeros_like(x)
        e[..., j] = h * scales[j]
        J[..., j] = (fun(x + e) - fun(x - e)) / (2 * h * scales[j])
    return J


def _assert_jac_close(J, Jfd, rtol=1e-6):
    # columnwise relative error, normalised by the column's magnitude
    for j in range(J.shape[-1]):
        scale = max(np.abs(Jfd[..., j]).max(), 1e-30)
        assert np.abs(J[..., j] - Jfd[..., j]).max() <= rtol * scale + 1e-12, j


@pytest.mark.parametrize("p", [P_PAPER, P_CONS, dataclasses.replace(P_CONS, sign_mode="exact", sign_My=1),
                               dataclasses.replace(P_PAPER, beta_b=0.2, k=0.012)])
def test_jacobians_vs_central_differences(p):
    rng = np.random.default_rng(5)
    x = random_states(rng, 8)
    if p.sign_mode == "smooth":
        x[:2, 4] = [0.02, -0.05]  # where h'(phi_dot) is large
    t = rng.uniform(0, p.period, 8)
    U = (1.02 * p.U_dagger, 0.07 * p.U_dagger)
    _assert_jac_close(hm.dZdx(x, p), fd_jac(lambda y: hm.Z(y, p), x, SCALES))
    _assert_jac_close(hm.dYdx(x, p), fd_jac(lambda y: hm.Y(y, p), x, SCALES))
    _assert_jac_close(hm.dfdx(t, x, p, U), fd_jac(lambda y: hm.f(t, y, p, U), x, SCALES))


def test_single_body_jacobian_and_structure():
    p = P_PAPER
    rng = np.random.default_rng(6)
    xs = np.stack([rng.uniform(-0.3, 0.3, 6), rng.normal(0, 0.3, 6), rng.normal(0, 5, 6)], -1)
    t = rng.uniform(0, p.period, 6)
    J = hm.single_body_dfdx(t, xs, p)
    _assert_jac_close(J, fd_jac(lambda y: hm.single_body_f(t, y, p), xs, np.array([0.1, 0.1, 1.0])))
    # plain cycle average at theta = w = theta_dot = 0: no pitch stiffness (spec §8.5: entry (3,1) = 0)
    tt = np.linspace(0, p.period, 2000, endpoint=False)
    A = hm.single_body_dfdx(tt, np.zeros(3), p).mean(axis=0)
    assert abs(A[2, 0]) < 1e-9 * np.abs(A).max()
    # hover balance of the averaged heave equation: mean of w_dot ~ 0 at the lift-balance amplitude
    wdot = hm.single_body_f(tt, np.zeros(3), dataclasses.replace(p, sign_mode="exact"))[:, 1]
    assert abs(wdot.mean()) < 1e-9 * p.g


def test_batched_equals_loop():
    p = P_CONS
    rng = np.random.default_rng(7)
    x = random_states(rng, 12).reshape(3, 4, 6)
    t = rng.uniform(0, p.period, (3, 4))
    U = (p.U_dagger * rng.uniform(0.9, 1.1, (3, 1)), 0.1 * p.U_dagger)
    F, J, Zb, Yb = hm.f(t, x, p, U), hm.dfdx(t, x, p, U), hm.Z(x, p), hm.Y(x, p)
    E = hm.energy(x, p)
    assert F.shape == (3, 4, 6) and J.shape == (3, 4, 6, 6) and E.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            Ui = (float(U[0][i, 0]), U[1])
            assert np.allclose(F[i, j], hm.f(float(t[i, j]), x[i, j], p, Ui), rtol=1e-13, atol=0)
            assert np.allclose(J[i, j], hm.dfdx(float(t[i, j]), x[i, j], p, Ui), rtol=1e-13, atol=0)
            assert np.allclose(Zb[i, j], hm.Z(x[i, j], p), rtol=1e-13, atol=0)
            assert np.allclose(Yb[i, j], hm.Y(x[i, j], p), rtol=1e-13, atol=0)
            assert np.isclose(E[i, j], hm.energy(x[i, j], p), rtol=1e-13)
    # t broadcast against a batch
    assert np.allclose(hm.f(0.01, x, p), hm.f(np.full((3, 4), 0.01), x, p))


def test_f_is_Z_plus_Y_tau():
    p = P_PAPER
    x = random_states(np.random.default_rng(8), 5)
    t = np.linspace(0, p.period, 5)
    U = (0.97 * p.U_dagger, 0.24 * p.U_dagger)
    tau = U[0] * np.cos(p.omega * t) + U[1] * np.sin(p.omega * t)
    assert np.allclose(hm.f(t, x, p, U), hm.Z(x, p) + hm.Y(x, p) * tau[:, None], rtol=1e-13)
    M, rhs = hm.eom(x, p)
    qdd = np.linalg.solve(M, (rhs + np.array([0, 1, 0]) * tau[:, None])[..., None])[..., 0]
    assert np.allclose(hm.f(t, x, p, U)[:, 3:], qdd, rtol=1e-10)


def test_symbolic_fields_match_numeric():
    p = P_PAPER
    Ze, Ye, xs = hm.symbolic_fields(p)
    d = hm.symbolic_derivation()
    fz = d.sp.lambdify(xs, list(Ze), modules="numpy")
    fy = d.sp.lambdify(xs, list(Ye), modules="numpy")
    for x in random_states(np.random.default_rng(9), 4):
        assert np.allclose(np.array(fz(*x), float), hm.Z(x, p), rtol=1e-10)
        assert np.allclose(np.array(fy(*x), float), hm.Y(x, p), rtol=1e-10)


# --------------------------------------------------------------------------------------------
# Parameter validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"R": -1.0}, "R"), ({"S": 0.0}, "S"), ({"r1_hat": 1.5}, "r1_hat"), ({"r2_hat": 0.4}, "r2_hat"),
        ({"r2_hat": 0.9}, "r2_hat"), ({"f_hz": 0.0}, "f_hz"), ({"alpha_m_deg": 95.0}, "alpha_m_deg"),
        ({"wing_mass_fraction": 0.0}, "wing_mass_fraction"),
        ({"wing_mass_fraction": 1.5}, "wing_mass_fraction"), ({"d_hat": -0.1}, "d_hat"), ({"k": -0.01}, "k"),
        ({"rho": -1.0}, "rho"), ({"I_yb": float("nan")}, "I_yb"),
        ({"beta_b": 2.0}, "beta_b"), ({"n_smooth": 0.0}, "n_smooth"), ({"theta_row": "full"}, "theta_row"),
        ({"sign_My": 0}, "sign_My"), ({"sign_mode": "tanh"}, "sign_mode"), ({"Phi_deg": 200.0}, "Phi_deg"),
    ],
)
def test_bad_parameters_raise(kwargs, field):
    with pytest.raises(ValueError, match=field):
        HawkmothParams(**kwargs)


def test_bad_types_and_shapes_raise():
    with pytest.raises(TypeError, match="m_b"):
        HawkmothParams(m_b="heavy")
    with pytest.raises(ValueError, match="shape"):
        hm.Z(np.zeros(5))
    with pytest.raises(TypeError):
        hm.Z(np.zeros(6), p="paper")


# --------------------------------------------------------------------------------------------
# The flier's environment extras (per-member torques, vertical gust, mass / inertia scales)
# --------------------------------------------------------------------------------------------


def _env_batch(n=7, seed=11):
    rng = np.random.default_rng(seed)
    x = random_states(rng, n)
    t = rng.uniform(0, P_PAPER.period, n)
    U1 = P_PAPER.U_dagger * (1 + 0.1 * rng.normal(size=n))
    U2 = 0.1 * P_PAPER.U_dagger * rng.normal(size=n)
    return rng, x, t, U1, U2


def _gust(wg):
    """(forward, down) wind with vertical gust ``wg`` (the hawkmoth ignores the forward part)."""
    wg = np.asarray(wg, dtype=float)
    return np.stack([np.zeros_like(wg), wg], axis=-1)


@pytest.mark.parametrize("p", [P_PAPER, P_CONS], ids=["paper", "consistent"])
def test_flier_zero_extras_equals_f(p):
    _, x, t, U1, U2 = _env_batch()
    z = np.zeros(x.shape[0])
    fl, u = HawkmothFlier(p), np.stack([U1, U2], -1)
    ref = hm.f(t, x, p, U=(U1, U2))
    assert np.array_equal(fl.f(t, x, u), ref)
    assert np.allclose(fl.f(t, x, u, wind=_gust(z), mods=Mods(1.0 + z, 1.0 + z)), ref,
                       rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("p", [P_PAPER, P_CONS], ids=["paper", "consistent"])
def test_flier_constant_gust_shifts_w_in_the_aerodynamics_only(p):
    # direct computation: M q̈ = rhs(x) − Q_aero(x) + Q_aero(x with w − w_g) + e_φ τ, with the
    # separately generated generalized_aero_forces; ż = w stays inertial.
    _, x, t, U1, U2 = _env_batch()
    wg = 0.7
    xs = x.copy()
    xs[:, 3] -= wg
    M, rhs = hm.eom(x, p)
    rhs = rhs - hm.generalized_aero_forces(x, p) + hm.generalized_aero_forces(xs, p)
    rhs[:, 1] += hm.torque(t, U1, U2, p.omega)
    acc = np.linalg.solve(M, rhs[..., None])[..., 0]
    want = np.concatenate([x[:, 3:], acc], axis=1)
    got = HawkmothFlier(p).f(t, x, np.stack([U1, U2], -1), wind=_gust(wg))
    assert np.allclose(got, want, rtol=1e-10, atol=1e-8)
    assert np.array_equal(got[:, 0], x[:, 3])


@pytest.mark.parametrize("p", [P_PAPER, P_CONS], ids=["paper", "consistent"])
def test_flier_per_member_arrays_equal_scalar_loop(p):
    rng, x, t, U1, U2 = _env_batch()
    n = x.shape[0]
    wg, dm, dI = rng.normal(0, 0.5, n), rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n)
    fl, u = HawkmothFlier(p), np.stack([U1, U2], -1)
    got = fl.f(t, x, u, wind=_gust(wg), mods=Mods(1.0 + dm, 1.0 + dI))
    for i in range(n):
        # independent route for the mass/inertia change: a modified parameter set (wing mass kept)
        q = dataclasses.replace(p, m_b=p.m_b * (1 + dm[i]), I_yb=p.I_yb * (1 + dI[i]),
                                wing_mass_fraction=p.wing_mass_fraction / (1 + dm[i]))
        one = HawkmothFlier(q).f(t[i], x[i], u[i], wind=_gust(wg[i]))
        assert np.allclose(got[i], one, rtol=1e-10, atol=1e-9)
        single = fl.f(t[i], x[i], u[i], wind=_gust(wg[i]), mods=Mods(1.0 + dm[i], 1.0 + dI[i]))
        assert np.allclose(got[i], single, rtol=1e-13, atol=1e-11)


def test_flier_bad_shapes_raise():
    _, x, t, U1, U2 = _env_batch()
    fl, u = HawkmothFlier(P_PAPER), np.stack([U1, U2], -1)
    with pytest.raises(ValueError, match="wind"):
        fl.f(t, x, u, wind=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="mass_scale"):
        fl.f(t, x, u, mods=Mods(np.nan, 1.0))


def test_averaging_split_is_the_field_and_matches_the_functions():
    """The AveragingFlier methods: f = Z + Y τ(t), the same numbers as the kernel functions."""
    from flapenv.models.protocol import AveragingFlier

    rng, x, t, U1, U2 = _env_batch(seed=5)
    fl, u = HawkmothFlier(P_PAPER), np.stack([U1, U2], -1)
    assert isinstance(fl, AveragingFlier)
    Z, Y = fl.drift_and_input_field(x)
    assert np.array_equal(Z, fl.drift(x)) and np.array_equal(Y, fl.input_field(x))
    assert np.array_equal(Z, hm.Z(x, P_PAPER)) and np.array_equal(Y, hm.Y(x, P_PAPER))
    assert np.allclose(Z + Y * fl.torque(t, u)[:, None], fl.f(t, x, u), rtol=1e-12, atol=1e-10)
    sig = np.where(rng.uniform(size=len(x)) < 0.5, -1.0, 1.0)
    assert np.array_equal(fl.drift_jacobian(x, sigma=sig), hm.dZdx(x, P_PAPER, sigma=sig))
    assert np.array_equal(fl.input_field_jacobian(x), hm.dYdx(x, P_PAPER))
    F, J, Yv = fl.f_dfdx_and_input_field(t[0], x[0], u[0])
    F0, J0, Y0 = hm.f_dfdx(t[0], x[0], P_PAPER, U=(U1[0], U2[0]))
    assert np.array_equal(F, F0) and np.array_equal(J, J0) and np.array_equal(Yv, Y0)


def test_f_dfdx_matches_separate_calls():
    _, x, t, U1, U2 = _env_batch()
    fx, J, Yx = hm.f_dfdx(t, x, P_CONS, U=(U1, U2))
    assert np.allclose(fx, hm.f(t, x, P_CONS, U=(U1, U2)), rtol=1e-13, atol=1e-10)
    assert np.allclose(J, hm.dfdx(t, x, P_CONS, U=(U1, U2)), rtol=1e-13, atol=1e-10)
    assert np.allclose(Yx, hm.Y(x, P_CONS), rtol=1e-13, atol=1e-10)


def test_ar_convention_flag():
    full = HawkmothParams(ar_convention="full")
    assert full.AR == pytest.approx(2 * P_PAPER.AR)
    assert agrees_printed(full.C_La, "4.45")
    with pytest.raises(ValueError, match="ar_convention"):
        HawkmothParams(ar_convention="half")


def test_flier_field_is_the_generic_f_t_x_p_contract():
    """FlierField: p = None (the given inputs), the inputs themselves, or another flier."""
    from flapenv.models.protocol import FlierField

    _, x, t, U1, U2 = _env_batch(seed=8)
    fl = HawkmothFlier(P_PAPER)
    ref = hm.f(t, x, P_PAPER, U=(U1, U2))
    assert np.array_equal(FlierField(fl).f(t, x, (U1, U2)), ref)
    assert np.array_equal(FlierField(fl, np.stack([U1, U2], -1)).f(t, x), ref)
    assert np.array_equal(FlierField().f(t, x, fl), hm.f(t, x, P_PAPER))
    field = FlierField(fl)
    J = field.dfdx(t, x, (U1, U2))
    assert np.array_equal(J, fl.f_and_dfdx(t, x, np.stack([U1, U2], -1))[1])
    with pytest.raises(TypeError, match="Flier"):
        FlierField().f(t, x, (U1, U2))
