import control
import numpy as np
import pytest

import flapenv
from controllers.evaluate import evaluate_policy
from controllers.linear import closed_loop_monodromy, floquet_lqr, interval_maps, periodic_dlqr
from controllers.policies import LinearPolicy, ZeroPolicy
from flapenv.envs.hawkmoth import HawkmothTask


@pytest.fixture(scope="module")
def hawkmoth():
    task = HawkmothTask()
    maps = interval_maps(task, 4)
    Q = np.diag(task.reward_weights / task.state_scale ** 2)
    R = np.diag(1.0 / task.action_scale ** 2)
    return task, maps, Q, R


def test_interval_maps_reproduce_floquet_multipliers(hawkmoth):
    task, maps, Q, R = hawkmoth
    mu = np.linalg.eigvals(maps.monodromy)
    ref = task.trim.multipliers
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(ref), atol=1e-5)


def test_periodic_riccati_with_one_interval_is_dlqr(hawkmoth):
    task, maps, Q, R = hawkmoth
    Phi, Gam = maps.monodromy, maps.wingbeat_input_matrix()
    K1, _ = periodic_dlqr(Phi[None], Gam[None], Q, R)
    K2, _, _ = control.dlqr(Phi, Gam, Q, R)
    np.testing.assert_allclose(K1[0], K2, rtol=1e-8, atol=1e-12 * np.abs(K2).max())


def test_floquet_lqr_stabilises_cycle_map_and_full_model(hawkmoth):
    task, maps, Q, R = hawkmoth
    des = floquet_lqr(maps, Q, R)
    assert np.max(np.abs(des.predicted_multipliers)) < 1.0
    mu, M, resid = closed_loop_monodromy(task, des.K, saturate=False)
    assert resid < 1e-6  # the trim cycle is a fixed point of the closed-loop wingbeat map
    assert np.max(np.abs(mu)) < 1.0
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(des.predicted_multipliers), atol=1e-4)


def test_linear_policy_reads_phase_and_scales(hawkmoth):
    task, maps, Q, R = hawkmoth
    K = np.zeros((4, 2, 6))
    K[1, 0, 2] = 1.0  # only at decision 1: δU1 = −δθ
    pol = LinearPolicy(K, task.state_scale, task.action_scale)
    obs = np.zeros(10, np.float32)
    obs[2] = 0.5  # δθ = 0.05 rad
    obs[6], obs[7] = np.cos(np.pi / 2), np.sin(np.pi / 2)  # phase 1/4 -> decision 1
    a, _ = pol.predict(obs)
    assert a[0] == pytest.approx(np.clip(-0.05 / task.action_scale[0], -1, 1)) and a[1] == 0
    obs[6], obs[7] = 1.0, 0.0  # decision 0: no gain
    assert np.all(pol.predict(obs)[0] == 0)


def test_lqr_succeeds_where_open_loop_fails(hawkmoth):
    task, maps, Q, R = hawkmoth
    pol = LinearPolicy.from_design(floquet_lqr(maps, Q, R), task)
    closed = evaluate_policy(pol, flapenv.HAWKMOTH_ID, 20, seed=123)
    open_ = evaluate_policy(ZeroPolicy(2), flapenv.HAWKMOTH_ID, 20, seed=123)
    assert closed["success_rate"] == 1.0 and open_["success_rate"] == 0.0
    assert open_["mean_time_in_envelope_s"] < closed["mean_time_in_envelope_s"]


@pytest.fixture(scope="module", params=["hawkmoth", "bird"])
def designs(request):
    import gymnasium as gym

    from controllers.evaluate import ALIASES, classical_designs

    env = gym.make(ALIASES[request.param]).unwrapped
    return request.param, env.task, classical_designs(request.param, env.task, env.core.cfg.decisions_per_wingbeat)


def test_averaged_lqr_stabilises_averaged_and_full_system(designs):
    alias, task, cd = designs
    des, mu, resid = cd["designs"]["averaged LQR"]
    ev = des.notes["closed_loop_eigenvalues"]
    assert np.all(ev.real < 0)  # averaged closed loop: open left half-plane
    assert np.max(np.abs(mu)) < 1.0  # full periodic model: inside the unit circle
    assert resid < 1e-6
    # the open-loop averaged model has the right instability count (one unstable mode/pair)
    n_unstable_avg = np.sum(cd["averaged_model"].eigenvalues.real > 1e-9)
    assert n_unstable_avg == np.sum(np.abs(task.trim.multipliers) > 1 + 1e-9)


def test_floquet_lqr_stabilises_both_models(designs):
    alias, task, cd = designs
    des, mu, _ = cd["designs"]["Floquet LQR"]
    assert np.max(np.abs(mu)) < 1.0
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(des.predicted_multipliers), atol=1e-4)


def test_ppo_smoke_train_save_reload_evaluate(tmp_path):
    from controllers.ppo import PPOConfig, SB3Policy, make_ppo, make_training_env

    cfg = PPOConfig(n_envs=8, n_steps=32, batch_size=64, n_epochs=1, total_timesteps=512)
    env = make_training_env(flapenv.HAWKMOTH_ID, cfg.n_envs, seed=0)
    model = make_ppo(env, cfg, seed=0)
    model.learn(total_timesteps=cfg.total_timesteps)
    assert model.num_timesteps >= 512
    model.save(tmp_path / "m")
    env.save(str(tmp_path / "vn.pkl"))
    pol = SB3Policy.load(tmp_path / "m.zip", tmp_path / "vn.pkl")
    res = evaluate_policy(pol, flapenv.HAWKMOTH_ID, 4, seed=0, max_episode_steps=8)
    assert 0.0 <= res["success_rate"] <= 1.0 and np.isfinite(res["mean_cost"])
    a1, _ = pol.predict(np.zeros(10, np.float32))
    a2, _ = SB3Policy(model, env).predict(np.zeros(10, np.float32))  # live statistics
    assert a1.shape == (2,) and np.all(np.abs(a1) <= 1)
    np.testing.assert_allclose(a1, a2, atol=1e-6)  # the saved statistics are the live ones


# --- issue 10, point 16: controllers.evaluate refuses a PPO run it cannot evaluate faithfully ----
def _saved_untrained(env_id, run_dir):
    from controllers.ppo import PPOConfig, make_ppo, make_training_env, save_pair

    env = make_training_env(env_id, 2, seed=0)
    model = make_ppo(env, PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1), seed=0)
    run_dir.mkdir(parents=True)
    save_pair(model, env, run_dir / "model.zip")
    env.close()


@pytest.fixture(scope="module")
def ppo_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ppo_runs")
    _saved_untrained(flapenv.HAWKMOTH_ID, root / "ok" / "hawkmoth")
    _saved_untrained(flapenv.BIRD_ID, root / "swapped" / "hawkmoth")  # a bird model in the hawkmoth slot
    return root


def test_evaluate_refuses_run_without_vecnormalize(ppo_runs, tmp_path):
    import shutil

    from controllers.evaluate import _ppo_policy, main

    assert _ppo_policy("hawkmoth", ppo_runs / "ok").vn is not None
    assert _ppo_policy("bird", ppo_runs / "ok") is None  # no bird run: PPO is left out, as before
    d = tmp_path / "hawkmoth"
    d.mkdir()
    shutil.copy(ppo_runs / "ok" / "hawkmoth" / "model.zip", d / "model.zip")
    # before: loaded without statistics and scored on raw observations
    with pytest.raises(FileNotFoundError, match="vecnormalize.pkl"):
        _ppo_policy("hawkmoth", tmp_path)
    with pytest.raises(SystemExit) as ex:  # the command refuses before computing anything
        main(["--env", "hawkmoth", "--ppo-dir", str(tmp_path)])
    assert ex.value.code == 2


def test_evaluate_refuses_model_of_another_env(ppo_runs):
    from controllers.evaluate import _ppo_policy
    from controllers.ppo import SB3Policy

    # before: a numpy broadcast error deep inside the episode loop
    with pytest.raises(ValueError, match=r"observation shape \(8,\).*HawkmothHover.*\(10,\)"):
        _ppo_policy("hawkmoth", ppo_runs / "swapped")
    pol = SB3Policy.load(ppo_runs / "swapped" / "hawkmoth" / "model.zip", ppo_runs / "swapped" / "hawkmoth" / "vecnormalize.pkl")
    with pytest.raises(ValueError, match="another environment"):
        evaluate_policy(pol, flapenv.HAWKMOTH_ID, 2, seed=0, max_episode_steps=2)


def test_evaluator_scores_the_terminal_step_of_a_crashing_member():
    """Same-step autoreset: at a terminal step the top-level info is the new episode's; the
    evaluator must read final_info, so a crash shows its terminal deviation (outside the
    envelope), not the fresh episode's near-zero one."""
    import gymnasium as gym

    from controllers.evaluate import evaluate_policy
    from controllers.policies import ZeroPolicy

    out = evaluate_policy(ZeroPolicy(2), flapenv.HAWKMOTH_ID, n_episodes=4, seed=0, record=4,
                          env_kwargs={"perturbation": 3.0, "perturbation_direction": "unstable"})
    assert out["terminated_rate"] == 1.0
    bound = gym.make(flapenv.HAWKMOTH_ID).unwrapped.core.env_bound
    traj = out["trajectories"]  # (steps, members, n), NaN after the episode ended
    for i in range(traj.shape[1]):
        last = traj[np.flatnonzero(np.all(np.isfinite(traj[:, i]), axis=1))[-1], i]
        assert np.any(np.abs(last) > bound), last
