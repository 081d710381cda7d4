"""The averaging-vs-Floquet study across frequency, the hawkmoth's ``frequency_factor`` and the
own-cycle reference of randomised animals."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import flapenv  # noqa: F401  (registers the ids)
from flapenv import own_cycles
from flapenv.models.hawkmoth import HawkmothParams
from flapenv.studies import frequency as fq
from flapenv.studies import hawkmoth as ha

#: the hawkmoth's unstable Floquet multiplier at 1x (DOP853 reference, docs/reproduction.md)
MU_1X = 1.041 + 1.245j


@pytest.fixture(scope="module")
def sweep():
    return fq.frequency_sweep((1.0, 3.0, 10.0), closed_loop=False, truncated=False, locate=False)


def test_averaged_model_is_frequency_invariant():
    a1 = ha.averaged_analysis(HawkmothParams(), "exact", "U2=0")
    a3 = ha.averaged_analysis(ha.high_frequency_params(None, 3.0), "exact", "U2=0")
    assert np.allclose(np.sort_complex(a1.eigenvalues), np.sort_complex(a3.eigenvalues), rtol=1e-6, atol=1e-6)
    assert a3.U_R_over_U_dagger == pytest.approx(a1.U_R_over_U_dagger, rel=1e-9)


def test_sweep_reproduces_the_known_1x_and_10x_values(sweep):
    p1, p3, p10 = sweep["points"]
    assert all(p["success"] for p in sweep["points"])
    assert abs(ha.unstable_pair(p1["multipliers"], discrete=True) - MU_1X) < 5e-3
    lam = ha.unstable_pair(sweep["averaged"]["exact"]["eigenvalues"])
    # 10x: within 2 % of the exact average (the reproduction's check, spec §8.4)
    assert abs(ha.unstable_pair(p10["exponents"]) - lam) / abs(lam) < 0.02
    err = [p["errors"]["exact"]["unstable_rel_error"] for p in sweep["points"]]
    assert err[0] > err[1] > err[2]


def test_error_falls_as_one_over_omega_squared(sweep):
    fs = [p["factor"] for p in sweep["points"]]
    err = [p["errors"]["exact"]["unstable_rel_error"] for p in sweep["points"]]
    fit = fq.fit_slope(fs, err, lo=3.0)
    assert fit["points"] == 2 and 1.8 < fit["slope"] < 2.2
    # thresholds interpolate between the grid points
    t5 = fq.threshold_factor(fs, err, 0.05)
    assert 1.0 < t5 < 3.0
    assert fq.threshold_factor(fs, err, 1e-9) is None


def test_match_modes_pairs_every_mode():
    ev = np.array([1 + 2j, 1 - 2j, 0, -3, -5 + 1j, -5 - 1j])
    m = fq.match_modes(ev * 1.01, ev)
    assert len(m["pairs"]) == 5 and m["max_rel_error"] == pytest.approx(0.01)


def test_closed_loop_matches_the_controllers_design():
    pytest.importorskip("control", reason="the controller designs need the [train] extra")
    from controllers.benchmark.frequency import averaged_lqr_across_frequency
    from controllers.designs.averaged import AVERAGED_DLQR_SETTINGS

    st = AVERAGED_DLQR_SETTINGS["hawkmoth"]
    assert st.hold == 1 and tuple(st.r_scale) == fq.AVERAGED_R_SCALE
    avg = fq.averaged_reference(truncated=False)["exact"]
    mine = fq.closed_loop_point(1.0, avg["A"], avg["B"])
    ref = averaged_lqr_across_frequency([1.0])[0]
    assert mine["predicted"] == pytest.approx(ref["predicted"], rel=1e-9)
    assert mine["measured"] == pytest.approx(ref["measured"], rel=1e-6)
    assert np.allclose(mine["K"], ref["K"], rtol=1e-6)


def test_env_frequency_factor(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    env = gym.make("flapenv/HawkmothHover-v0", frequency_factor=3.0)
    env.reset(seed=0, options={"perturbation": 0.0})
    task = env.unwrapped.task
    p = task.flier.params
    assert p.f_hz == pytest.approx(3 * 26.3) and p.n == pytest.approx(HawkmothParams().n)
    assert task.trim.period == pytest.approx(HawkmothParams().period / 3)
    assert task.trim.params["f_hz"] == pytest.approx(3 * 26.3)  # the cycle was solved for the factor
    for _ in range(8):  # on the cycle with zero action: it stays there
        _, _, term, _, info = env.step(np.zeros(2))
    assert not term and np.max(np.abs(info["deviation"] / task.state_scale)) < 1e-6
    env.close()
    with pytest.raises(ValueError, match="frequency_factor"):
        gym.make("flapenv/HawkmothHover-v0", frequency_factor=100.0)


@pytest.mark.parametrize("flier, point", [("hawkmoth", {"mass": 0.07, "inertia": -0.13}),
                                          ("bird", {"mass": -0.07, "inertia": 0.13})])
def test_own_cycle_interpolation_error_far_below_the_success_radius(flier, point):
    from flapenv.envs.simulation import SUCCESS_RADIUS

    g = own_cycles.grid_for(flier)
    solve = own_cycles._solver(flier, own_cycles._default_params(flier))
    x, u, _ = solve(point, None)
    xi = g.cycles([[point[a] for a in g.axes]])[0]
    err = np.max(own_cycles.weighted_distance(flier, xi - x))
    assert err < 0.02 * SUCCESS_RADIUS
    assert np.allclose(g.trim_inputs([[point[a] for a in g.axes]])[0], u, rtol=1e-3)
    assert not g.inside([[0.3] * len(g.axes)])[0]


@pytest.mark.parametrize("env_id", ["flapenv/HawkmothHover-v0", "flapenv/BirdFlight-v0"])
def test_own_cycle_success_equals_success_at_nominal_parameters(env_id):
    rng = np.random.default_rng(0)
    env = gym.make(env_id)
    env.reset(seed=3)
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=3)
    for _ in range(30):
        a = rng.uniform(-0.3, 0.3, (3, 2))
        _, _, te, tr, info = env.step(a[0])
        assert info["is_success_own_cycle"] == info["is_success"]
        if te or tr:
            env.reset()
        _, _, _, _, vinfo = venv.step(a)
        assert np.array_equal(vinfo["is_success_own_cycle"], vinfo["is_success"])
    env.close()
    venv.close()


def test_randomised_member_is_measured_against_its_own_cycle():
    venv = gym.make_vec("flapenv/HawkmothHover-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        randomize={"mass": 0.1, "inertia": 0.1})
    venv.reset(seed=5)
    core = venv.unwrapped.core
    oc = core.own_cycle
    assert oc.own.all()
    pts = np.stack([core.mass_scale - 1, core.inertia_scale - 1], axis=-1)
    want = own_cycles.grid_for("hawkmoth").cycles(pts)[:, :-1]
    assert np.array_equal(oc.x_own, want)
    _, _, _, _, info = venv.step(np.zeros((4, 2)))
    assert info["is_success_own_cycle"].dtype == bool
    venv.close()


def test_evaluator_frequency_scenario_and_own_cycle_rows():
    pytest.importorskip("control", reason="the controller designs need the [train] extra")
    from controllers import registry as controllers
    from controllers.benchmark.episodes import evaluate_controller
    from controllers.benchmark.evaluate import DEFAULT_SCENARIOS, SCENARIOS
    from controllers.benchmark.frequency import frequency_scenario
    from flapenv.envs.control import ControlModel

    assert "frequency" not in DEFAULT_SCENARIOS
    assert set(SCENARIOS["frequency"]) == {"hawkmoth", "hawkmoth_altitude", "hawkmoth_gusts"}
    spec = controllers.controller("floquet_lqr")
    res = frequency_scenario("flapenv/HawkmothHover-v0", 4, 0, controller=spec, factors=(3.0,))
    assert set(res) == {3.0} and 0.0 <= res[3.0]["success_rate"] <= 1.0
    # own-cycle success: the nominal success when nothing is randomised
    env = gym.make("flapenv/HawkmothHover-v0").unwrapped
    pol = spec.build(ControlModel.from_env(env))
    r = evaluate_controller(pol, "flapenv/HawkmothHover-v0", 6, seed=1)
    assert r["success_rate_own_cycle"] == r["success_rate"]
    r = evaluate_controller(pol, "flapenv/HawkmothHover-v0", 6, seed=1, env_kwargs={"randomize": {"mass": 0.1}})
    assert 0.0 <= r["success_rate_own_cycle"] <= 1.0
