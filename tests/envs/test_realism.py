"""Sensor/actuator realism options and constraint reporting (off by default, seeded)."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flapenv

IDS = [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID]
ON = {"obs_noise": None, "obs_delay": 2, "act_noise": 0.1, "act_delay": 1, "act_lag": 0.02}


def _noise(env_id):
    return [0.001, 0.01, 0.01, 0.01, 1.0, 0.2] if "Hawk" in env_id else [0.05, 0.05, 0.05, 0.005]


def _run(env, seed, n=12, a=0.3):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(n):
        obs, r, term, trunc, info = env.step(np.full(2, a * (-1) ** k, np.float32))
        out.append(obs)
        if term:
            break
    return np.array(out), info


@pytest.mark.parametrize("env_id", IDS)
def test_realism_is_seeded_checked_and_reported(env_id):
    kw = dict(ON, obs_noise=_noise(env_id))
    a, info = _run(gym.make(env_id, realism=kw), 3)
    b, _ = _run(gym.make(env_id, realism=kw), 3)
    np.testing.assert_array_equal(a, b)
    c, _ = _run(gym.make(env_id), 3)
    assert not np.array_equal(a, c)
    assert "applied_action" in info and info["constraint_margin"].shape == ((6 if "Hawk" in env_id else 4) + 2,)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        check_env(gym.make(env_id, realism=kw).unwrapped, skip_render_check=True)
    assert not rec, [str(w.message) for w in rec]
    v = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", realism=kw)
    o, _ = v.reset(seed=3)
    np.testing.assert_array_equal(o[0], a[0])
    o, *_ = v.step(np.full((1, 2), 0.3))
    np.testing.assert_array_equal(o[0], a[1])  # the vector env draws the same per-member streams


@pytest.mark.parametrize("env_id", IDS)
def test_observation_delay_returns_the_observation_of_k_decisions_ago(env_id):
    plain, _ = _run(gym.make(env_id), 5)
    delayed, _ = _run(gym.make(env_id, realism={"obs_delay": 2}), 5)
    np.testing.assert_array_equal(delayed[2:], plain[:-2])
    np.testing.assert_array_equal(delayed[1], plain[0])  # the delay line starts full of the first obs


@pytest.mark.parametrize("env_id", IDS)
def test_actuator_delay_and_lag(env_id):
    env = gym.make(env_id, realism={"act_delay": 1})
    env.reset(seed=0)
    _, _, _, _, i1 = env.step(np.array([0.5, -0.5], np.float32))
    _, _, _, _, i2 = env.step(np.array([0.1, 0.2], np.float32))
    np.testing.assert_array_equal(i1["applied_action"], [0.0, 0.0])
    np.testing.assert_allclose(i2["applied_action"], [0.5, -0.5])
    tau = 0.05
    env = gym.make(env_id, realism={"act_lag": tau})
    env.reset(seed=0)
    dt = env.unwrapped.core.dt
    alpha = 1 - np.exp(-dt / tau)
    for k in range(1, 4):
        _, _, _, _, info = env.step(np.ones(2, np.float32))
        np.testing.assert_allclose(info["applied_action"], 1 - (1 - alpha) ** k, rtol=1e-12)


@pytest.mark.parametrize("env_id", IDS)
def test_constraint_margins_and_continuing_through_violations(env_id):
    env = gym.make(env_id)
    env.reset(seed=0, options={"perturbation": 0.0})
    _, _, _, _, info = env.step(np.array([0.5, -1.0], np.float32))
    m = info["constraint_margin"]
    n = len(m) - 2
    np.testing.assert_allclose(m[n:], [0.5, 0.0])
    assert np.all(m[:n] > 0.9) and not info["constraint_violation"]  # one decision from the cycle
    # push far along the unstable mode: the default env terminates, the continuing one pays a cost
    opts = {"perturbation": 9.0, "perturbation_direction": "unstable"}
    stop = gym.make(env_id)
    stop.reset(seed=1, options=opts)
    go = gym.make(env_id, realism={"terminate_on_violation": False, "violation_cost": 2.0})
    go.reset(seed=1, options=opts)
    seen = False
    for _ in range(200):
        _, r1, t1, _, i1 = stop.step(np.zeros(2, np.float32))
        _, r2, t2, _, i2 = go.step(np.zeros(2, np.float32))
        if t1:
            assert i1["constraint_violation"] and r1 == 0.0
            if not t2:
                excess = np.sum(np.maximum(0, -i2["constraint_margin"][:n]))
                assert excess > 0 and r2 == pytest.approx(i2["reward_tracking"] + i2["reward_effort"] - 2.0 * excess)
                seen = True
            break
    assert seen


def test_bad_realism_options():
    for bad, err in (({"obs_delay": -1}, ValueError), ({"act_lag": 0.0}, ValueError), ({"obs_noise": [1, 2]}, ValueError),
                     ({"obs_noise": {"zz": 1.0}}, ValueError), ({"lag": 1}, ValueError), ({"act_noise": "x"}, TypeError),
                     ("on", TypeError)):
        with pytest.raises(err, match="realism"):
            gym.make(flapenv.HAWKMOTH_ID, realism=bad)


@pytest.mark.parametrize("env_id", IDS)
def test_first_observation_of_every_episode_is_measured(env_id):
    """Reset and autoreset observations go through the sensor model (and fill the delay line),
    seeded, equal in the scalar and the vector env; the dynamics and rewards are those without
    sensor noise at the reset."""
    n = 6 if "Hawk" in env_id else 4
    noisy = {"obs_noise": _noise(env_id), "obs_delay": 1}
    plain = gym.make(env_id)
    env = gym.make(env_id, realism=noisy)
    o_clean, _ = plain.reset(seed=3)
    o1, info1 = env.reset(seed=3)
    o2, _ = gym.make(env_id, realism=noisy).reset(seed=3)
    np.testing.assert_array_equal(o1, o2)  # seeded
    assert not np.array_equal(o1[:n], o_clean[:n]) and np.array_equal(o1[n:], o_clean[n:])  # the deviation slots
    np.testing.assert_array_equal(info1["deviation"], plain.reset(seed=3)[1]["deviation"])  # the truth is unchanged
    o_next, *_ = env.step(np.zeros(2, np.float32))
    np.testing.assert_array_equal(o_next, o1)  # obs_delay 1: the first step shows the first measurement
    # a later reset without a seed, and the vector env's autoresets in both modes
    env.reset()
    v = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3,
                     realism=noisy)
    w = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3,
                     realism=noisy, autoreset_mode="next_step")
    s = gym.make(env_id, realism=noisy, max_episode_steps=3)
    c = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3)
    ov, _ = v.reset(seed=8)
    ow, _ = w.reset(seed=8)
    os_, _ = s.reset(seed=8)
    c.reset(seed=8)
    np.testing.assert_array_equal(ov, ow)
    np.testing.assert_array_equal(ov[0], os_)
    for k in range(3):
        ov, rv, *_ = v.step(np.zeros((2, 2)))
        ow, rw, *_ = w.step(np.zeros((2, 2)))
        oc, rc, *_ = c.step(np.zeros((2, 2)))
        s.step(np.zeros(2))
        np.testing.assert_array_equal(rv, rc)  # the same flight as without sensor noise
    ow, *_ = w.step(np.zeros((2, 2)))  # next-step mode: the reset step
    os_, _ = s.reset()
    np.testing.assert_array_equal(ov, ow)
    np.testing.assert_array_equal(ov[0], os_)
    oc, _ = c.reset(seed=8)
    assert not np.array_equal(ov[:, :n], c.unwrapped.core.observe()[0][:, :n])
