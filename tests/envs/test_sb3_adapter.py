import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the SB3 adapter tests need the [train] extra")
from stable_baselines3.common.env_util import make_vec_env

import flapenv
from flapenv.envs.sb3 import SB3VecEnv

ENV_IDS = [i for i in (flapenv.HAWKMOTH_ID, getattr(flapenv, "BIRD_ID", None)) if i in gym.registry]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_adapter_follows_sb3_vecenv_protocol(env_id):
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", max_episode_steps=5)
    env = SB3VecEnv(venv, seed=0)
    obs = env.reset()
    assert obs.shape == (4,) + venv.single_observation_space.shape
    for k in range(5):
        obs, rew, dones, infos = env.step(np.zeros((4,) + venv.single_action_space.shape))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(venv.single_observation_space.contains(i["terminal_observation"]) for i in infos)
    assert rew.dtype == np.float32 and len(infos) == 4


def test_adapter_rejects_next_step_autoreset():
    from gymnasium.vector import AutoresetMode

    venv = gym.make_vec(flapenv.HAWKMOTH_ID, num_envs=2, vectorization_mode="vector_entry_point")
    venv.metadata = dict(venv.metadata, autoreset_mode=AutoresetMode.NEXT_STEP)
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(venv)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_make_vec_env_over_scalar_env(env_id):
    env = make_vec_env(env_id, n_envs=2, seed=0)
    obs = env.reset()
    obs, rew, dones, infos = env.step(np.zeros((2,) + env.action_space.shape))
    assert obs.shape[0] == 2 and np.all(np.isfinite(obs))
