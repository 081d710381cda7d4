"""The factors κ_θ, κ_D and the paper-as-printed parameter set of the hawkmoth.

κ_θ and κ_D reach the compiled kernels exactly as documented (checked against the loads of the
lambdified sympy oracle), the default model runs the κ-free kernels, and
:meth:`HawkmothParams.paper_as_printed` reproduces the paper's printed averaged eigenvalues,
the dominant entries of its eq. 26 and its shooting results at the tolerances stated in
``docs/reproduction.md`` ("The paper's printed numbers"). The paper's values are targets.
"""

import dataclasses
import math

import numpy as np
import pytest

from flapenv.models import _hawkmoth_kernels as gen
from flapenv.models import hawkmoth as hm
from flapenv.models.hawkmoth import HawkmothParams
from flapenv.reproduce.hawkmoth import PAPER
from flapenv.studies import hawkmoth as ha

P = HawkmothParams()


def _states(n=40, seed=3):
    rng = np.random.default_rng(seed)
    x = np.empty((n, 6))
    x[:, 0] = rng.normal(0, 0.01, n)
    x[:, 1] = rng.uniform(-1.2, 1.2, n)
    x[:, 2] = rng.uniform(-0.8, 0.8, n)
    x[:, 3] = rng.normal(0, 0.5, n)
    x[:, 4] = rng.normal(0, 150.0, n)
    x[:, 5] = rng.normal(0, 10.0, n)
    return x


def _rel(a, b):
    return abs(complex(a) - complex(b)) / abs(complex(b))


@pytest.mark.parametrize("row", ["paper", "consistent"])
def test_kappa_theta_scales_the_Mx_term_of_Q_theta(row):
    """Q_θ = −κ_θ M_x cos η sin φ + M_y cos φ − M_z sin η sin φ: the compiled θ-row of the
    rhs moves by −(κ_θ − 1) M_x cos η sin φ (M_x from the sympy loads), nothing else moves."""
    x = _states()
    base = dataclasses.replace(P, theta_row=row)
    q = dataclasses.replace(base, kappa_theta=2.0)
    assert q.kernel_variant == f"{row}_kappa" and base.kernel_variant == row
    sig = np.sign(x[:, 4])  # σ = ±1: the model is reduced with σ² = 1
    M0, r0 = hm.eom(x, base, sigma=sig)
    M1, r1 = hm.eom(x, q, sigma=sig)
    Mx = hm.aero_loads(x, base, sigma=sig)["M_x"]
    expect = -(2.0 - 1.0) * Mx * sig * math.cos(base.alpha_m) * np.sin(x[:, 1])
    scale = np.max(np.abs(r0[:, 2]))
    assert np.max(np.abs((r1[:, 2] - r0[:, 2]) - expect)) < 1e-12 * scale
    assert np.max(np.abs(expect)) > 1e-3 * scale  # the term is not negligible here
    assert np.array_equal(M0, M1)
    assert np.allclose(r1[:, :2], r0[:, :2], rtol=1e-13, atol=1e-15 * np.max(np.abs(r0)))


def test_kappa_D_scales_the_translational_flap_drag_in_Q_phi():
    """Q_φ = (κ_D M_x⁽⁰⁾ + M_x − M_x⁽⁰⁾) sin η − M_z cos η, M_x⁽⁰⁾ = −½ ρ C_Lα I31 sin η φ̇|φ̇|;
    M_x⁽⁰⁾ is the oracle's M_x at w = θ̇ = 0."""
    x = _states()
    q = dataclasses.replace(P, kappa_D=0.125)
    sig = np.sign(x[:, 4])  # σ = ±1: the model is reduced with σ² = 1
    _, r0 = hm.eom(x, P, sigma=sig)
    _, r1 = hm.eom(x, q, sigma=sig)
    x0 = x.copy()
    x0[:, [3, 5]] = 0.0
    Mx0 = hm.aero_loads(x0, P, sigma=sig)["M_x"]
    s_a = math.sin(P.alpha_m)
    assert np.allclose(Mx0, -0.5 * P.rho * P.C_La * P.I_mn(3, 1) * s_a * sig * x[:, 4] ** 2, rtol=1e-12)
    expect = (0.125 - 1.0) * Mx0 * s_a
    scale = np.max(np.abs(r0[:, 1]))
    assert np.max(np.abs((r1[:, 1] - r0[:, 1]) - expect)) < 1e-12 * scale
    assert np.allclose(r1[:, [0, 2]], r0[:, [0, 2]], rtol=1e-13, atol=1e-15 * np.max(np.abs(r0)))
    # the lambdified generalised forces (oracle path) agree with the compiled kernels
    assert np.allclose(hm.generalized_aero_forces(x, q, sig)[:, 1] - hm.generalized_aero_forces(x, P, sig)[:, 1],
                       expect, rtol=1e-9, atol=1e-12 * scale)


def test_default_runs_the_kappa_free_kernels():
    """κ = 1 selects the kernels generated with κ substituted (no κ among their arguments); the
    κ kernels at κ = 1 give the same numbers to rounding."""
    assert P.kernel_variant == "paper" and P._kernel_data[0] == 0
    for row in ("paper", "consistent"):
        assert "kap_th" not in getattr(gen, f"KAPPA_ARGS_{row}")
        assert "kap_D" not in getattr(gen, f"KAPPA_ARGS_{row}")
    from flapenv.models import _hawkmoth_numba as nb

    x = _states()
    vals = P._symbol_values
    K = np.array(gen.kappa_paper_kappa(*[vals[n] for n in gen.KAPPA_ARGS_paper_kappa]), float)
    _, _, K0, C = P._kernel_data
    IN = np.zeros((x.shape[0], 7))
    a, b = np.empty((x.shape[0], 12)), np.empty((x.shape[0], 12))
    nb.values_batch(0, 0, x, IN, C, K0, a)
    nb.values_batch(hm.KERNEL_VARIANTS.index("paper_kappa"), 0, x, IN, C, K, b)
    assert np.allclose(a, b, rtol=1e-12, atol=1e-13 * np.abs(a).max(axis=0))


def test_kappa_validation_and_paper_as_printed_fields():
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="kappa_theta"):
            HawkmothParams(kappa_theta=bad)
    with pytest.raises(TypeError, match="kappa_D"):
        HawkmothParams(kappa_D="1")
    q = HawkmothParams.paper_as_printed()
    assert (q.sign_My, q.d_hat, q.wing_mass_fraction, q.kappa_theta, q.kappa_D) == (1, 0.0, 0.057, 2.0, 0.125)
    assert q.k_hinge == pytest.approx(0.44 * q.c_bar, rel=1e-15)
    assert q.theta_row == "paper" and HawkmothParams.paper_as_printed(theta_row="consistent").theta_row == "consistent"


def test_cycle_records_without_the_kappa_fields_match_the_default():
    """A shipped cycle recorded before κ existed is the κ = 1 cycle; κ ≠ 1 is other parameters."""
    from flapenv.cycles import load_trim
    from flapenv.trimming import mismatch

    tc = load_trim("hawkmoth")
    rec = dict(tc.params)
    rec.pop("kappa_theta", None)
    rec.pop("kappa_D", None)
    old = dataclasses.replace(tc, meta=dict(tc.meta, params=rec))
    assert mismatch("hawkmoth", old, P) is None
    assert "kappa_theta" in mismatch("hawkmoth", old, dataclasses.replace(P, kappa_theta=2.0))


@pytest.fixture(scope="module")
def printed():
    return ha.paper_printed_analysis(HawkmothParams.paper_as_printed())


def test_paper_as_printed_averaged_eigenvalues_match_eq26(printed):
    """At the printed point the three eigenvalue groups are within 2.5 % of the paper's
    (measured: 1.7 %, 1.4 %, 1.0 %); the physical default at the same point misses by > 15 %."""
    ev = printed.eigenvalues
    E = PAPER["avg_eigs"]
    assert _rel(ha.unstable_pair(ev), E["unstable"]) < 0.025
    stable = ev[(ev.imag > 1e-9) & (ev.real < 0)][0]
    assert _rel(stable, E["stable"]) < 0.025
    assert _rel(ha.heave_mode(ev), E["heave"]) < 0.025
    assert ha.mode_structure(ev)["structural"] == 1
    default = ha.paper_printed_analysis(P)
    assert _rel(ha.unstable_pair(default.eigenvalues), E["unstable"]) > 0.15


def test_paper_as_printed_dominant_entries_match_eq26(printed):
    """The entries that set the modes (A44, A53, A55, A62, A64, A65) are within 6 % of eq. 26
    (measured 3.0, 4.4, 5.0, 0.2, 0.5, 5.2 %); A63, the pitch stiffness, is not reproduced
    (−13.7 vs −72.96: docs/reproduction.md)."""
    A, T = printed.A, PAPER["A_rows456"]
    for (r, c) in ((3, 3), (4, 2), (4, 4), (5, 1), (5, 3), (5, 4)):
        assert abs(A[r, c] / T[r - 3, c] - 1) < 0.06, (r + 1, c + 1, A[r, c], T[r - 3, c])
    assert abs(printed.A63 / PAPER["A63"] - 1) > 0.5


def test_paper_as_printed_shooting_matches_the_paper_at_10x():
    """10 × frequency (n held): U_R/U† within 1e-4 and the unstable multiplier within 1e-3 of
    the paper's (measured 3e-5 and 3e-4)."""
    q = ha.high_frequency_params(HawkmothParams.paper_as_printed())
    r = ha.hover_orbit(q, U2=0.0)
    assert r.success
    assert abs(r.U_R_over_U_dagger - PAPER["hf"]["U_R"]) < 1e-4
    assert abs(ha.unstable_pair(r.floquet.multipliers, True) - PAPER["hf"]["unstable"]) < 1e-3
    assert abs(ha.heave_mode(r.floquet.multipliers, True) - PAPER["hf"]["heave"]) < 1e-3


def test_report_third_column_only_where_given():
    """The reports' tables and row dicts carry the paper-as-printed column only when set."""
    from flapenv.reproduce.common import Row, format_table

    plain = [Row("a", 2.0, 1.0)]
    assert "paper as printed" not in format_table("t", plain)
    assert "paper_as_printed" not in plain[0].as_dict()
    both = plain + [Row("b", 4.0, 3.0, printed=5.0)]
    text = format_table("t", both)
    assert "paper as printed" in text and "| 5 | 25.00% |" in text
    assert both[1].as_dict()["paper_as_printed_rel_diff"] == pytest.approx(0.25)
