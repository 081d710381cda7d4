"""The Floquet-LQR designed around each task's target reaches it, and the registered reward
thresholds separate it from the open loop."""

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from controllers.benchmark.episodes import evaluate_controller
from controllers.designs.linear import floquet_lqr, interval_maps, task_weights
from controllers.policies import LinearPolicy, ZeroPolicy

NEW_IDS = [flapenv.HAWKMOTH_ALTITUDE_ID, flapenv.HAWKMOTH_GUSTS_ID, flapenv.BIRD_CLIMB_ID, flapenv.BIRD_GUSTS_ID,
           flapenv.BIRD_DESCEND_ID]
D_ENV = {"Hawkmoth": 4, "Bird": 2}


def _D(env_id):
    return D_ENV["Hawkmoth" if "Hawkmoth" in env_id else "Bird"]


# -- the LQR designed around each task's target reaches it; the registered thresholds -----------
def _returns(policy, env_id, n, seed):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=seed)
    ret, alive = np.zeros(n), np.ones(n, bool)
    for _ in range(gym.spec(env_id).max_episode_steps):
        obs, r, term, trunc, _ = venv.step(policy.predict(obs)[0])
        ret += np.where(alive, r, 0.0)
        alive &= ~(term | trunc)
    return ret


@pytest.mark.parametrize("env_id", NEW_IDS)
def test_floquet_lqr_designed_for_the_target_reaches_it(env_id):
    task = gym.make(env_id).unwrapped.task
    Q, R = task_weights(task)
    lqr = LinearPolicy.from_design(floquet_lqr(interval_maps(task, _D(env_id)), Q, R), task)
    n = 16
    res = evaluate_controller(lqr, env_id, n, seed=20_000)
    ol = evaluate_controller(ZeroPolicy(2), env_id, n, seed=20_000)
    assert res["success_rate"] == 1.0 and ol["success_rate"] == 0.0, (res["success_rate"], ol["success_rate"])
    thr = gym.spec(env_id).reward_threshold
    assert np.mean(_returns(lqr, env_id, n, 20_000)) >= thr > np.mean(_returns(ZeroPolicy(2), env_id, n, 20_000))
