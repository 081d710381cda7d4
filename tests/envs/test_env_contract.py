"""Property-based guard of the environment contract (hypothesis).

Whatever a user throws at ``reset``/``step``/the constructor — NaN, ±inf, huge numbers, wrong
dtypes and shapes, unknown or ill-typed options, odd seeds — an env either raises a clear
``ValueError``/``TypeError`` that names the offending argument, or returns finite observations
inside the observation space, ``float`` rewards and ``bool`` flags. Default profile: a few dozen
examples per property (seconds); ``pytest -m bench`` runs the long profile.
"""

import os

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flapenv

IDS = list(flapenv.ENV_IDS)  # the regulation tasks and the tasks beyond regulation
assert len(IDS) == len(flapenv.registry.TASKS) == 7  # every declared task is under contract
PROFILE = dict(max_examples=int(os.environ.get("FLAPENV_HYPOTHESIS_EXAMPLES", 25)), deadline=None,
               derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

_ENVS = {}


def _env(env_id, vector=False):
    key = (env_id, vector)
    if key not in _ENVS:
        _ENVS[key] = (gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point") if vector
                      else gym.make(env_id))
    return _ENVS[key]


weird_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e300, -1e300, 0.0, 1.0]))
weird_values = st.one_of(weird_floats, st.integers(-10**6, 10**6), st.text(max_size=3), st.none(), st.booleans(),
                         st.lists(weird_floats, max_size=4))


def _check_obs(space, obs):
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32
    assert np.all(np.isfinite(obs)) and space.contains(obs), obs


def _names_argument(err, *names):
    msg = str(err)
    assert any(n in msg for n in names), (names, msg)


@st.composite
def actions(draw, shape):
    kind = draw(st.sampled_from(["finite", "weird", "shape", "dtype"]))
    if kind == "finite":
        return np.asarray(draw(st.lists(st.floats(-3, 3), min_size=int(np.prod(shape)), max_size=int(np.prod(shape)))),
                          np.float32).reshape(shape)
    if kind == "weird":
        vals = draw(st.lists(weird_floats, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
        return np.asarray(vals).reshape(shape)
    if kind == "shape":
        n = draw(st.integers(0, 7).filter(lambda k: k != int(np.prod(shape))))
        return np.zeros(n)
    return draw(st.sampled_from([["a"] * int(np.prod(shape)), object(), None, "x"]))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("vector", [False, True])
@settings(**PROFILE)
@given(data=st.data())
def test_step_contract(env_id, vector, data):
    env = _env(env_id, vector)
    seed = data.draw(st.integers(0, 2**31 - 1))
    env.reset(seed=seed)
    space = env.single_observation_space if vector else env.observation_space
    shape = env.action_space.shape
    for _ in range(data.draw(st.integers(1, 4))):
        a = data.draw(actions(shape))
        try:
            obs, r, term, trunc, info = env.step(a)
        except (ValueError, TypeError) as e:
            _names_argument(e, "action")
            continue
        if vector:
            for o in obs:
                _check_obs(space, o)
            assert r.dtype == np.float64 and np.all(np.isfinite(r))
            assert term.dtype == np.bool_ and trunc.dtype == np.bool_
            if "final_obs" in info:
                for i in np.flatnonzero(info["_final_obs"]):
                    _check_obs(space, info["final_obs"][i])
        else:
            _check_obs(space, obs)
            assert type(r) is float and np.isfinite(r)
            assert type(term) is bool and type(trunc) is bool
            if term or trunc:
                env.reset()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("vector", [False, True])
@settings(**PROFILE)
@given(options=st.one_of(
    st.none(),
    st.dictionaries(st.sampled_from(["perturbation", "perturbation_direction", "phase", "randomize", "perturbaton",
                                     "reset_mask"]), weird_values, max_size=3),
    st.fixed_dictionaries({"randomize": st.dictionaries(st.sampled_from(["mass", "inertia", "root_offset", "span"]),
                                                        weird_values, max_size=2)}),
), seed=st.one_of(st.none(), st.integers(-5, 2**32 + 5), st.text(max_size=2), weird_floats))
def test_reset_contract(env_id, vector, options, seed):
    env = _env(env_id, vector)
    try:
        obs, info = env.reset(seed=seed, options=options)
    except (ValueError, TypeError) as e:
        names = ["seed", "options"] + list(options or {})
        names += [k for v in (options or {}).values() if isinstance(v, dict) for k in v]
        _names_argument(e, *names)
        env.reset(seed=0)  # the env stays usable after a refused reset
        return
    space = env.single_observation_space if vector else env.observation_space
    for o in (obs if vector else [obs]):
        _check_obs(space, o)


@pytest.mark.parametrize("env_id", IDS)
@settings(**dict(PROFILE, max_examples=max(5, PROFILE["max_examples"] // 2)))
@given(kw=st.dictionaries(st.sampled_from(["perturbation", "decisions_per_wingbeat", "perturbation_direction",
                                           "randomize", "gust", "turbulence", "realism", "gust_schedule",
                                           "climb_m", "target"]), weird_values, max_size=2))
def test_constructor_contract(env_id, kw):
    # climb_m / target belong to the altitude / climb tasks: elsewhere Python's TypeError names them
    try:
        env = gym.make(env_id, **kw)
    except (ValueError, TypeError) as e:
        _names_argument(e, *(list(kw) + ["gust", "turbulence", "amplitude", "duration", "start", "sigma", "realism",
                                         "gust_schedule"]))
        return
    obs, _ = env.reset(seed=0)
    _check_obs(env.observation_space, obs)
    obs, r, term, trunc, _ = env.step(env.action_space.sample())
    _check_obs(env.observation_space, obs)
    assert type(r) is float


@pytest.mark.bench
@pytest.mark.parametrize("env_id", IDS)
def test_long_profile(env_id):
    """The long profile: ``FLAPENV_HYPOTHESIS_EXAMPLES=500 pytest -m bench -k long_profile``."""
    os.environ.setdefault("FLAPENV_HYPOTHESIS_EXAMPLES", "500")
    import subprocess
    import sys

    subprocess.run([sys.executable, "-m", "pytest", "-q", __file__, "-m", "not bench", "-k", env_id.split("/")[1][:4]],
                   check=True, env=dict(os.environ))
