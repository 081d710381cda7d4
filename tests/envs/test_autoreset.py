"""The native vector env's two autoreset modes and Gymnasium's vector wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import vector as vw

import flapenv
from flapenv.envs import FlierVectorEnv

ID = flapenv.HAWKMOTH_ID
WRAPPERS = {
    "NormalizeObservation": lambda e: vw.NormalizeObservation(e),
    "TransformObservation": lambda e: vw.TransformObservation(e, lambda o: np.clip(o, -5, 5)),
    "FlattenObservation": lambda e: vw.FlattenObservation(e),
    "DtypeObservation": lambda e: vw.DtypeObservation(e, np.float64),
}


def _make(mode=None, n=3, **kw):
    if mode is not None:
        kw["autoreset_mode"] = mode
    return gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=12, **kw)


def test_mode_is_declared_per_instance_and_checked():
    assert _make().metadata["autoreset_mode"] == AutoresetMode.SAME_STEP  # the default keeps earlier behaviour
    assert _make("next_step").metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert _make(AutoresetMode.NEXT_STEP).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert FlierVectorEnv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP  # the class is not changed
    for bad in ("disabled", AutoresetMode.DISABLED, 1, 2.5):
        with pytest.raises(ValueError, match="autoreset_mode"):
            _make(bad)


@pytest.mark.parametrize("name", list(WRAPPERS))
def test_gymnasium_vector_wrappers_in_next_step_mode(name):
    env = WRAPPERS[name](_make("next_step"))
    obs, _ = env.reset(seed=0)
    assert obs.shape[0] == 3
    pending = np.zeros(3, bool)
    for _ in range(30):
        obs, rew, term, trunc, info = env.step(np.zeros((3, 2), np.float32))
        assert np.all(np.isfinite(obs))
        assert np.all(rew[pending] == 0) and not np.any((term | trunc)[pending])  # the reset step
        pending = term | trunc
    assert name != "DtypeObservation" or obs.dtype == np.float64
    env.close()


@pytest.mark.parametrize("name", list(WRAPPERS))
def test_gymnasium_vector_wrappers_refuse_same_step_mode(name):
    # Gymnasium's observation wrappers cannot tell a same-step reset observation apart: they
    # refuse the mode, and the error names it (the reason to ask for next_step)
    with pytest.raises(ValueError, match="autoreset_mode"):
        WRAPPERS[name](_make("same_step"))


def _episodes(env, mode, n_steps, actions):
    """Per member: the list of finished episodes' observation sequences."""
    n = env.num_envs
    obs, _ = env.reset(seed=5)
    cur = [[obs[i]] for i in range(n)]
    eps = [[] for _ in range(n)]
    queue = [list(actions[:, i]) for i in range(n)]
    pending = np.zeros(n, bool)
    for _ in range(n_steps):
        a = np.stack([np.zeros(2) if pending[i] else queue[i].pop(0) for i in range(n)])
        obs, rew, term, trunc, info = env.step(a)
        for i in range(n):
            if pending[i]:
                cur[i] = [obs[i]]
            elif term[i] or trunc[i]:
                cur[i].append(info["final_obs"][i] if mode == "same_step" else obs[i])
                eps[i].append(np.array(cur[i]))
                cur[i] = [obs[i]]
            else:
                cur[i].append(obs[i])
        pending = (term | trunc) if mode == "next_step" else np.zeros(n, bool)
    return eps


@pytest.mark.parametrize("kw", [{}, {"turbulence": True, "realism": {"obs_noise": [0.005] * 6, "act_noise": 0.05,
                                                                      "obs_delay": 1}}])
def test_both_modes_run_the_same_episodes(kw):
    acts = np.random.default_rng(1).uniform(-1, 1, (80, 3, 2))
    same = _episodes(_make("same_step", **kw), "same_step", 60, acts)
    nxt = _episodes(_make("next_step", **kw), "next_step", 75, acts)
    for i in range(3):
        m = min(len(same[i]), len(nxt[i]))
        assert m >= 3
        for e in range(m):
            np.testing.assert_array_equal(same[i][e], nxt[i][e])


def test_next_step_reset_step_info_is_the_new_episodes():
    env = _make("next_step", n=2, perturbation=0.0)
    env.reset(seed=0)
    for k in range(12):
        obs, rew, term, trunc, info = env.step(np.zeros((2, 2)))
    assert trunc.all() and "final_obs" not in info
    obs, rew, term, trunc, info = env.step(np.ones((2, 2)))  # ignored: both members reset
    assert np.all(rew == 0) and not term.any() and not trunc.any()
    assert not info["_is_success"].any() and not info["is_success"].any()
    assert info["_phase"].all() and np.all(info["wingbeat"] == 0)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)  # previous action of a fresh episode
