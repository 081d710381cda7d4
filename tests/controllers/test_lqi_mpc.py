"""The sampled-data averaged LQR, integral action (LQI) and constrained periodic MPC. Few
episodes and short horizons: the file runs in well under a minute."""

import numpy as np
import pytest
import gymnasium as gym

import flapenv
from controllers.benchmark.episodes import evaluate_controller as evaluate
from controllers.benchmark.episodes import steady_state_deviation
from controllers.benchmark.gain_sweep import averaged_gain_sweep
from controllers.designs.averaged import averaged_design, averaged_model, input_prediction_error
from controllers.designs.linear import (closed_loop_monodromy, floquet_lqr, integrator_maps, interval_maps,
                                        periodic_dlqr, task_weights, zoh_discretize)
from controllers.designs.lqi import lqi_design
from controllers.policies import LinearPolicy, LQIPolicy, MPCPolicy
from flapenv.envs.control import ControlModel

IDS = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}
D_ENV = {"hawkmoth": 4, "bird": 2}


@pytest.fixture(scope="module", params=["hawkmoth", "bird"])
def flier(request):
    alias = request.param
    task = ControlModel.from_env(gym.make(IDS[alias]).unwrapped)
    return alias, task, task.interval_maps()


# --- 1. averaged LQR designed on the sampled-and-held averaged model ---------------------------
def test_zoh_discretisation_is_the_held_input_solution():
    from scipy.signal import cont2discrete

    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    Ad, Bd = zoh_discretize(A, B, 0.3)
    Ad2, Bd2, *_ = cont2discrete((A, B, np.eye(4), 0), 0.3, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd2, rtol=1e-10, atol=1e-12)


def test_averaged_design_predicts_the_full_model_within_5_percent(flier):
    alias, task, _ = flier
    des = averaged_design(task)
    pred = np.max(np.abs(des.predicted_multipliers))
    mu, _, resid = closed_loop_monodromy(task, des.K, saturate=False)
    meas = np.max(np.abs(mu))
    assert resid < 1e-6
    assert meas < 1.0 and pred < 1.0
    assert abs(meas / pred - 1.0) < 0.05, (pred, meas)
    # the prediction is the design's own discrete closed loop, eig(A_d − B_d K)^hold
    Ad, Bd = des.notes["A_d"], des.notes["B_d"]
    ev = np.linalg.eigvals(Ad - Bd @ des.K[0]) ** des.notes["hold"]
    assert np.max(np.abs(ev)) == pytest.approx(pred, rel=1e-10)


def test_averaging_needs_the_whole_wingbeat_hold_on_the_hawkmoth():
    """The breakdown the gain sweep shows: VOC averaging describes the stroboscopic map, so the
    same averaged design with the input held half a wingbeat leaves the real flier unstable,
    and the U2 column of the true half-beat maps flips sign between the half-beats."""
    task = ControlModel.from_env(gym.make(IDS["hawkmoth"]).unwrapped)
    rows = averaged_gain_sweep(task, holds=(1, 2), scales=(1.0, 1e-2))
    by = {(r["hold"], r["R_scale"]): r for r in rows}
    assert by[1, 1.0]["stable"] and abs(by[1, 1.0]["rel_error"]) < 0.05
    assert not by[2, 1.0]["stable"]  # predicted stable, measured unstable
    assert by[2, 1.0]["predicted"] < 1.0 < by[2, 1.0]["measured"]
    assert by[1, 1e-2]["rel_error"] > 0.1  # higher gain: the prediction breaks down
    maps2 = interval_maps(task, 2)
    G = maps2.Gamma[:, [1, 2, 5], 1]  # U2 → φ, θ, θ̇ over each half-beat
    np.testing.assert_allclose(G[0], -G[1], rtol=0.05)
    err = input_prediction_error(task, 1, maps=interval_maps(task, 1))
    err2 = input_prediction_error(task, 2, maps=maps2)
    assert err[0, 1] < 0.5 < err2[:, 1].max()  # U2: predicted held a beat, not held half a beat


def test_plot_gain_sweep_draws_every_hold():
    import matplotlib

    matplotlib.use("Agg")
    from controllers.benchmark.gain_sweep import plot_gain_sweep

    task = ControlModel.from_env(gym.make(IDS["bird"]).unwrapped)
    rows = averaged_gain_sweep(task, holds=(1, 2), scales=(1.0, 0.1))
    assert {r["hold"] for r in rows} == {1, 2} and len(rows) == 4
    fig = plot_gain_sweep(rows, title="bird")
    assert len(fig.axes[0].get_lines()) == 2 * 2 + 2  # predicted + measured per hold, unit line, shipped


def test_averaged_lqr_succeeds_nominal_and_gust(flier):
    from controllers.benchmark.evaluate import SCENARIOS

    alias, task, _ = flier
    pol = LinearPolicy.from_design(averaged_design(task), task)
    n = 24 if alias == "hawkmoth" else 16
    for sc in ("nominal", "gust"):
        r = evaluate(pol, IDS[alias], n, seed=20_000, env_kwargs=SCENARIOS[sc][alias])
        assert r["success_rate"] >= 0.95, (alias, sc, r["success_rate"])


# --- 2. integral action ------------------------------------------------------------------------
def test_integrator_maps_and_measured_lqi_multipliers(flier):
    alias, task, maps = flier
    des = lqi_design(task, "floquet", maps=maps)
    Pa, Ga = integrator_maps(maps.Phi, maps.Gamma, des.C, des.h)
    n = task.n_state
    np.testing.assert_array_equal(Pa[:, n:, :n], np.broadcast_to(des.h * des.C, Pa[:, n:, :n].shape))
    assert np.all(Ga[:, n:] == 0)
    mu, _, resid = closed_loop_monodromy(task, des.K, saturate=False, integrator=(des.C, des.h))
    assert resid < 1e-6 and np.max(np.abs(mu)) < 1.0
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(des.predicted_multipliers), atol=1e-4)


def test_averaged_lqi_is_stable_on_the_full_model(flier):
    alias, task, _ = flier
    des = lqi_design(task, "averaged")
    mu, _, _ = closed_loop_monodromy(task, des.K, saturate=False, integrator=(des.C, des.h))
    assert np.max(np.abs(des.predicted_multipliers)) < 1.0 and np.max(np.abs(mu)) < 1.0


def test_averaged_hawkmoth_cannot_integrate_pitch():
    """In the averaged model a constant U2 is a time shift of the drive (no steady effect): with
    a θ integrator the augmented sampled model has an uncontrollable mode at 1 (PBH rank test in
    normalised units), so the averaged LQI integrates z only."""
    from controllers.designs.lqi import output_matrix

    task = ControlModel.from_env(gym.make(IDS["hawkmoth"]).unwrapped)
    am = averaged_model(task)
    T = task.trim.period
    Ad, Bd = zoh_discretize(am.A, am.B, T)
    ratio = {}
    for outs in (("z", "theta"), ("z",)):
        C = output_matrix(task, outs)
        Pa, Ga = integrator_maps(Ad, Bd, C, T)
        s = np.concatenate([task.state_scale, np.abs(C) @ task.state_scale * T])
        M = np.hstack([Pa[0] * s[None, :] / s[:, None] - np.eye(s.size), Ga[0] * task.action_scale / s[:, None]])
        sv = np.linalg.svd(M, compute_uv=False)
        ratio[outs] = sv[-1] / sv[0]
    assert ratio[("z", "theta")] < 1e-8 < 1e-3 < ratio[("z",)], ratio
    z_only = lqi_design(task, "averaged")
    assert z_only.outputs == ("z",) and np.max(np.abs(z_only.predicted_multipliers)) < 0.99


@pytest.mark.parametrize("alias, kind, cases", [
    ("hawkmoth", "floquet", dict(mass_scale=[1.07, 0.93])),
    ("hawkmoth", "averaged", dict(mass_scale=[1.07, 0.93])),
    # the bird's mass offset is mostly the angle of attack a heavier bird needs (w): with two
    # inputs it stays (0.36 → 0.34); the root offset is a moment offset the integrators remove
    ("bird", "floquet", dict(input_offset=[[0.0, 0.005], [0.0, -0.005]])),
    ("bird", "averaged", dict(input_offset=[[0.0, 0.005], [0.0, -0.005]])),
])
def test_lqi_removes_the_steady_offset(alias, kind, cases):
    task = ControlModel.from_env(gym.make(IDS[alias]).unwrapped)
    maps = interval_maps(task, D_ENV[alias])
    Q, R = task_weights(task)
    lqr_des = floquet_lqr(maps, Q, R) if kind == "floquet" else averaged_design(task)
    lqr = steady_state_deviation(LinearPolicy.from_design(lqr_des, task), IDS[alias], n_wingbeats=40, **cases)
    lqi_des = lqi_design(task, kind, maps=maps if kind == "floquet" else None)
    lqi = steady_state_deviation(LQIPolicy.from_design(lqi_des, task), IDS[alias], n_wingbeats=40, **cases)
    assert not lqr["terminated"].any() and not lqi["terminated"].any()
    assert np.all(lqr["distance"] > 0.25)  # a real offset: half the success radius or more
    assert np.all(lqi["distance"] * 5 <= lqr["distance"]), (lqr["distance"], lqi["distance"])


def test_lqi_policy_memory_per_member_and_reset():
    task = ControlModel.from_env(gym.make(IDS["hawkmoth"]).unwrapped)
    des = lqi_design(task, "floquet")
    pol = LQIPolicy.from_design(des, task)
    obs = np.zeros((3, 10), np.float32)
    obs[:, 0] = 0.5  # δz = 5 mm
    obs[:, 6] = 1.0  # phase 0
    obs[:, 8] = 0.1  # a previous action: not an episode start
    a1, _ = pol.predict(obs)
    xi1 = pol.xi.copy()
    np.testing.assert_allclose(xi1[:, 0], des.h * 0.005)
    pol.predict(obs)
    pol.reset(np.array([False, True, False]))
    assert np.all(pol.xi[1] == 0) and np.all(pol.xi[[0, 2], 0] > xi1[0, 0])
    pol.predict(obs, episode_start=np.array([True, False, False]))  # SB3's convention
    assert pol.xi[0, 0] == pytest.approx(des.h * 0.005)
    obs[2, 8:] = 0.0  # the env's reset sets the previous action to 0: a new episode
    pol.predict(obs)
    assert pol.xi[2, 0] == pytest.approx(des.h * 0.005)
    # the integrator changes the action: the same observation after integrating gives another one
    pol.reset()
    b1, _ = pol.predict(obs)
    b2, _ = pol.predict(obs)
    np.testing.assert_allclose(b1, a1, atol=1e-7)
    assert np.any(np.abs(b2 - b1) > 1e-6)


# --- 3. constrained periodic MPC ---------------------------------------------------------------
@pytest.fixture(scope="module")
def hawk_mpc():
    pytest.importorskip("osqp")
    from controllers.designs.mpc import PeriodicMPC

    task = ControlModel.from_env(gym.make(IDS["hawkmoth"]).unwrapped)
    maps = task.interval_maps()
    return task, maps, PeriodicMPC.from_model(task, maps=maps, horizon_wingbeats=2)


def test_mpc_equals_floquet_lqr_without_active_constraints(hawk_mpc):
    task, maps, mpc = hawk_mpc
    Q, R = task_weights(task)
    K = floquet_lqr(maps, Q, R).K
    np.testing.assert_allclose(mpc.K, K, rtol=1e-8, atol=1e-10 * np.abs(K).max())
    rng = np.random.default_rng(1)
    for k in range(8):
        dx = 0.1 * rng.standard_normal(task.n_state) * task.state_scale
        j = k % 4
        a, info = mpc.solve(dx, j)
        lqr = -(K[j] @ dx) / task.action_scale
        assert np.max(np.abs(lqr)) < 0.5  # no bound active
        np.testing.assert_allclose(a, lqr, atol=1e-6)
    # as a policy on env observations: the LinearPolicy's actions
    obs = np.zeros((4, 10), np.float32)
    obs[:, :6] = 0.1 * rng.standard_normal((4, 6))
    ph = np.arange(4) / 4
    obs[:, 6], obs[:, 7] = np.cos(2 * np.pi * ph), np.sin(2 * np.pi * ph)
    a_mpc, _ = MPCPolicy(mpc, task.state_scale).predict(obs)
    a_lqr, _ = LinearPolicy(K, task.state_scale, task.action_scale).predict(obs)
    np.testing.assert_allclose(a_mpc, a_lqr, atol=1e-6)


def test_mpc_respects_the_input_bounds(hawk_mpc):
    task, maps, mpc = hawk_mpc
    rng = np.random.default_rng(2)
    active = 0
    for k in range(6):
        dx = 4.0 * rng.standard_normal(task.n_state) * task.state_scale
        a, info = mpc.solve(dx, k % 4)
        U = info["solution"][mpc._iu:mpc._is]
        assert np.all(np.abs(U) <= 1.0 + 1e-6), np.abs(U).max()
        assert np.all(np.abs(a) <= 1.0)
        active += np.sum(np.abs(U) > 1 - 1e-6)
        assert info["solve_time"] > 0
    assert active > 0  # the bounds did bind


@pytest.mark.slow
def test_mpc_succeeds_where_the_saturating_lqr_fails():
    """Ten times less torque authority (0.5 % U†) and a perturbation of 2.5 along the unstable
    pair: the clipped Floquet-LQR loses episodes, the MPC (same Q, R, same cycle map, the bounds
    in the problem) keeps them, at lower cost."""
    pytest.importorskip("osqp")
    kw = {"action_fraction": 0.005, "perturbation": 2.5, "perturbation_direction": "unstable"}
    task = ControlModel.from_env(gym.make(IDS["hawkmoth"], action_fraction=0.005).unwrapped)
    maps = interval_maps(task, 4)
    Q, R = task_weights(task)
    lqr = evaluate(LinearPolicy.from_design(floquet_lqr(maps, Q, R), task), IDS["hawkmoth"], 12, seed=20_000,
                   env_kwargs=kw)
    pol = MPCPolicy.from_model(task, maps=maps, horizon_wingbeats=2)
    mpc = evaluate(pol, IDS["hawkmoth"], 12, seed=20_000, env_kwargs=kw)
    assert lqr["mean_effort"] > 0.1  # the LQR saturates
    assert lqr["success_rate"] <= 0.75 and mpc["success_rate"] == 1.0, (lqr["success_rate"], mpc["success_rate"])
    assert mpc["mean_cost"] < lqr["mean_cost"]
    st = pol.solve_time_stats()
    assert st["n"] > 0 and np.isfinite(st["median"])
