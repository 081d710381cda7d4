"""Gymnasium-facing tests of the flier environments (every registered id)."""

import os
import pickle
import warnings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import flapenv

#: every registered id (the contract: checkers, seeding, scalar == vector, validation, rendering)
ENV_IDS = [i for i in flapenv.ENV_IDS if i in gym.registry]
#: the regulation tasks, whose episodes start on the reference cycle in calm air (the physics
#: tests below that assume it; the tasks beyond regulation have theirs in tests/envs/test_tasks.py)
REGULATION_IDS = [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID]

# Warnings we accept from the checkers, and why: none is needed today (both checkers are silent);
# add the message fragment and the reason here if a checker starts warning about a deliberate
# choice.
WHITELIST = ()


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


@pytest.fixture(params=REGULATION_IDS)
def regulation_id(request):
    return request.param


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "human"])
def test_gymnasium_env_checker(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=False)
    bad = [str(w.message) for w in rec if not any(s in str(w.message) for s in WHITELIST)]
    assert not bad, bad
    env.close()


def test_sb3_env_checker(env_id):
    sb3_check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    bad = [str(w.message) for w in rec if not any(s in str(w.message) for s in WHITELIST)]
    assert not bad, bad


def test_make_variants(env_id):
    a = gym.make(env_id)
    b = gym.make("flapenv:" + env_id)
    v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert a.observation_space == b.observation_space == v.single_observation_space
    assert v.num_envs == 3 and v.metadata["autoreset_mode"].name == "SAME_STEP"
    assert a.spec.max_episode_steps is not None


def _rollout(env, seed, n, action_seed=0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.array(out)


def test_same_seed_same_trajectory(env_id):
    a = _rollout(gym.make(env_id), 7, 50)
    b = _rollout(gym.make(env_id), 7, 50)
    np.testing.assert_array_equal(a, b)
    c = _rollout(gym.make(env_id), 8, 50)
    assert not np.array_equal(a[:5], c[:5])


def test_vector_env_with_one_member_equals_scalar_env(env_id):
    steps = 12
    scalar = gym.make(env_id, max_episode_steps=steps)
    vec = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=steps)
    o1, _ = scalar.reset(seed=3)
    o2, _ = vec.reset(seed=3)
    np.testing.assert_array_equal(o1, o2[0])
    rng = np.random.default_rng(1)
    n_resets = 0
    for _ in range(3 * steps):
        a = rng.uniform(-1, 1, scalar.action_space.shape).astype(np.float32)
        o1, r1, t1, tr1, _ = scalar.step(a)
        o2, r2, t2, tr2, info = vec.step(a[None])
        assert r1 == pytest.approx(r2[0], abs=1e-12) and t1 == t2[0] and tr1 == tr2[0]
        if t1 or tr1:  # autoreset in the same step: compare the final obs, then the new episode
            np.testing.assert_array_equal(o1, info["final_obs"][0])
            o1, _ = scalar.reset()
            n_resets += 1
        np.testing.assert_array_equal(o1, o2[0])
    assert n_resets >= 2


def test_pickle_round_trip(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    a = np.full(env.action_space.shape, 0.3, dtype=np.float32)
    o1 = env.step(a)[0]
    o2 = clone.step(a)[0]
    np.testing.assert_array_equal(o1, o2)


def _floquet_run(env, direction, phase, beats, size=1e-4):
    # 1e-4 (normalised) is linear to < 0.1 % in the rates, and keeps the fastest stable mode
    # (|mu| = 0.197: 3e-4 of its start after 5 beats) above the trim cycle's residual floor
    # (~1e-10); at 1e-6 that mode sinks into the floor and its measured rate wanders by 4 %.
    d = env.unwrapped.core.cfg.decisions_per_wingbeat
    _, info = env.reset(seed=11, options={"perturbation": size, "perturbation_direction": direction, "phase": phase})
    c0 = info["floquet_coordinates"]
    for _ in range(beats * d):
        _, _, term, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert not term
    c1 = info["floquet_coordinates"]  # real pairs (Re, Im): no complex numbers in info
    assert c0.dtype == np.float64 and c0.shape[-1] == 2
    return c0[:, 0] + 1j * c0[:, 1], c1[:, 0] + 1j * c1[:, 1]


def test_zero_action_stays_on_trim_cycle(regulation_id):
    env = gym.make(regulation_id)
    core = env.unwrapped.core
    env.reset(seed=0, options={"perturbation": 0.0})
    for _ in range(10 * core.cfg.decisions_per_wingbeat):
        _, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert not term
    # the only deviation left is the shooting residual amplified by the unstable multiplier
    assert np.max(np.abs(info["deviation"]) / core.scale) < 1e-4


@pytest.mark.parametrize("phase", [0.0, 0.5])
def test_unstable_and_stable_modes_grow_at_their_multipliers(regulation_id, phase):
    env = gym.make(regulation_id)
    mu = env.unwrapped.task.trim.multipliers
    beats = 5
    for direction in ("unstable", "stable"):
        c0, c1 = _floquet_run(env, direction, phase, beats)
        i = int(np.argmax(np.abs(c0)))  # the excited mode
        rate = (abs(c1[i]) / abs(c0[i])) ** (1 / beats)
        assert rate == pytest.approx(abs(mu[i]), rel=0.03), (direction, rate, abs(mu[i]))


def test_leaving_the_envelope_terminates_cleanly(env_id):
    env = gym.make(env_id)
    env.reset(seed=0, options={"perturbation": 3.0, "perturbation_direction": "unstable"})
    for _ in range(400):
        obs, r, term, trunc, info = env.step(np.ones(env.action_space.shape, np.float32))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        if term:
            break
    assert term and r == 0.0


def test_many_random_steps_stay_finite(env_id):
    n = 1000 if "Hawkmoth" in env_id else 250  # a bird step costs ~10x a hawkmoth step
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(100):  # 1e5 (hawkmoth) / 2.5e4 (bird) env steps, several episodes each
        obs, r, term, trunc, _ = vec.step(rng.uniform(-1, 1, vec.action_space.shape))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(decisions_per_wingbeat=7), "decisions_per_wingbeat"),
        (dict(perturbation=-1.0), "perturbation"),
        (dict(perturbation_direction="sideways"), "perturbation_direction"),
        (dict(randomize={"wingspan": 0.1}), "randomize"),
        (dict(render_mode="ascii"), "render_mode"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode.*:UserWarning")  # gym.make warns before we raise
def test_bad_arguments(env_id, kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gym.make(env_id, **kw)


def test_reset_options_validated(env_id):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="phase"):
        env.reset(seed=0, options={"phase": 1.5})


def test_record_video_wrapper(env_id, tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make(env_id, render_mode="rgb_array"), str(tmp_path / "videos"), episode_trigger=lambda k: True,
                      disable_logger=True)
    env.reset(seed=0)
    for _ in range(6):
        env.step(np.zeros(env.action_space.shape, np.float32))
    env.close()
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_gust_perturbs_and_turbulence_is_seeded(regulation_id):
    gust = {"amplitude": 0.5 if "Hawkmoth" in regulation_id else 2.0, "duration": 0.1, "start": 0.0}
    runs = {}
    for name, kw in (("calm", {}), ("gust", {"gust": gust}), ("turb", {"turbulence": True}), ("turb2", {"turbulence": True})):
        env = gym.make(regulation_id, **kw)
        _, info = env.reset(seed=5, options={"perturbation": 0.0})
        for _ in range(4):
            _, _, term, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        runs[name] = info["deviation"]
    scale = gym.make(regulation_id).unwrapped.core.scale
    assert np.max(np.abs(runs["calm"]) / scale) < 1e-5
    assert np.max(np.abs(runs["gust"]) / scale) > 1e-3  # the gust pushes the flier off the cycle
    assert np.max(np.abs(runs["turb"]) / scale) > 1e-4
    np.testing.assert_array_equal(runs["turb"], runs["turb2"])  # same seed, same turbulence


def test_parameter_randomisation_changes_dynamics_reproducibly(regulation_id):
    names = gym.make(regulation_id).unwrapped.task.randomizable
    spec = {n: (0.005 if n == "root_offset" else 0.2) for n in names}
    devs = []
    for _ in range(2):
        env = gym.make(regulation_id, randomize=spec)
        _, info = env.reset(seed=9, options={"perturbation": 0.0})
        for _ in range(4):
            _, _, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        devs.append(info["deviation"])
    np.testing.assert_array_equal(devs[0], devs[1])
    assert np.max(np.abs(devs[0]) / env.unwrapped.core.scale) > 1e-4  # off-nominal flier leaves the cycle


def test_vector_reset_mask_resets_only_masked_members(env_id):
    v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs0, _ = v.reset(seed=0)
    for _ in range(2):
        obs1, *_ = v.step(np.zeros((3,) + v.single_action_space.shape))
    obs2, _ = v.reset(options={"reset_mask": np.array([True, False, False])})
    np.testing.assert_array_equal(obs2[1:], obs1[1:])
    assert not np.array_equal(obs2[0], obs1[0])


def test_hawkmoth_rejects_horizontal_gust():
    with pytest.raises(ValueError, match="vertical"):
        gym.make(flapenv.HAWKMOTH_ID, gust={"direction": "horizontal"})


# -- hostile input (nothing silently wrong) ---------------------------------------------
def test_per_reset_randomize_applies_to_that_episode_only(env_id):
    env = gym.make(env_id)
    core = env.unwrapped.core
    env.reset(seed=0, options={"randomize": {"mass": 0.4}})
    assert core.mass_scale[0] != 1.0
    env.reset()  # plain reset: nominal again
    assert core.mass_scale[0] == 1.0 and core.inertia_scale[0] == 1.0
    v = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", max_episode_steps=2)
    v.reset(seed=0, options={"randomize": {"mass": 0.4}})
    assert np.all(v.unwrapped.core.mass_scale != 1.0)
    for _ in range(2):  # the autoreset after truncation uses the constructor's (empty) randomisation
        v.step(np.zeros((4, 2)))
    np.testing.assert_array_equal(v.unwrapped.core.mass_scale, 1.0)


@pytest.mark.parametrize("spec", [{"mass": 2.0}, {"inertia": 1.0}, {"mass": -0.1}, {"mass": float("nan")}])
def test_randomize_ranges_validated_at_construction(env_id, spec):
    with pytest.raises(ValueError, match=r"randomize\[.*\] must be in \[0, 0.5\]"):
        gym.make(env_id, randomize=spec)
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="randomize"):
        env.reset(seed=0, options={"randomize": spec})


def test_non_finite_actions_are_refused_before_integration(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    x0 = env.unwrapped.core.x.copy()
    for bad in (np.array([np.nan, 0.0]), np.array([0.0, np.inf]), np.array([-np.inf, np.nan])):
        with pytest.raises(ValueError, match="action must be finite"):
            env.step(bad.astype(np.float32))
    np.testing.assert_array_equal(env.unwrapped.core.x, x0)  # nothing was integrated
    v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    a = np.zeros((3, 2))
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"member\(s\) \[1\]"):
        v.step(a)
    obs, *_ = v.step(np.zeros((3, 2)))  # the batch is still usable
    assert np.all(np.isfinite(obs))


def test_divergence_terminates_the_member_cleanly(env_id):
    """A gust far beyond any physical value blows the integration up: the member terminates with
    integration_ok False and a finite, in-space observation; the other members carry on."""
    gust = {"amplitude": 1e12, "duration": 0.5, "start": 0.0}
    env = gym.make(env_id, gust=gust)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and r == 0.0 and not info["integration_ok"]
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point",
                     turbulence={"sigma": (0.0, 0.0)})
    v.reset(seed=0)
    core = v.unwrapped.core
    core.x[1, :] = 1e300  # member 1 far off: its RK4 stages overflow
    obs, r, term, trunc, info = v.step(np.zeros((3, 2)))
    assert term[1] and not info["integration_ok"][1] and info["integration_ok"][0]
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(info["final_obs"][1]))


@pytest.mark.parametrize("mask", [[0, 2, 1], [True, False], np.ones((3, 1), bool), np.array([1, 0, 1]), [True] * 4])
def test_reset_mask_validated(env_id, mask):
    v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask must be a boolean array of shape"):
        v.reset(options={"reset_mask": mask})


def test_unknown_options_and_bad_disturbances_refused(env_id):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="perturbaton"):
        env.reset(seed=0, options={"perturbaton": 0.1})
    with pytest.raises(ValueError, match="start_range"):
        gym.make(env_id, gust={"start_range": (0.0, float("inf"))})
    with pytest.raises(TypeError, match="amplitude"):
        gym.make(env_id, gust={"amplitude": "x"})
    with pytest.raises(TypeError, match="gust"):
        gym.make(env_id, gust={"amplitud": 1.0})


def test_sb3_adapter_refuses_unknown_options(env_id):
    pytest.importorskip("stable_baselines3")
    from flapenv.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point"), seed=0)
    venv.set_options({"perturbaton": 0.1})
    with pytest.raises(ValueError, match="perturbaton"):
        venv.reset()


def test_vector_env_lifecycle_and_seeds(env_id):
    v = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match="before reset"):
        v.step(np.zeros((2, 2)))
    with pytest.raises(TypeError, match="seed"):
        v.reset(seed=np.random.default_rng(0))
    with pytest.raises(ValueError, match="seed"):
        v.reset(seed=-3)
    v.reset(seed=[1, 2])
    v.step(np.zeros((2, 2)))
    v.close()
    with pytest.raises(RuntimeError, match="closed"):
        v.step(np.zeros((2, 2)))


def test_info_has_success_reward_parts_and_no_complex_numbers(regulation_id):
    env = gym.make(regulation_id)
    env.reset(seed=0, options={"perturbation": 0.0})
    obs, r, term, trunc, info = env.step(np.full(2, 0.5, np.float32))
    assert info["is_success"] is True  # on the cycle: inside the success radius
    assert r == pytest.approx(info["reward_tracking"] + info["reward_effort"], abs=1e-12)
    assert info["reward_effort"] == pytest.approx(-0.05 * 0.25)
    for k, val in info.items():
        assert not np.iscomplexobj(val), k


def test_frames_inside_a_decision_and_render_settings(env_id):
    env = gym.make(env_id, render_mode="rgb_array_list", render_frames_per_decision=5, render_width=320,
                   render_height=200)
    env.reset(seed=0)
    first = env.render()
    assert len(first) == 1 and first[0].shape == (200, 320, 3)
    env.step(np.full(2, 0.5, np.float32))
    frames = env.render()
    assert len(frames) == 5 and all(f.shape == (200, 320, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])  # the wing moves inside the decision
    u = env.unwrapped
    assert u.metadata["render_fps"] == pytest.approx(5 / (u.core.dt * u._slow))
    assert env.render() == []  # frames are handed out once
    with pytest.raises(ValueError, match="render_frames_per_decision"):
        gym.make(env_id, render_mode="rgb_array_list", render_frames_per_decision=7)
    with pytest.raises(ValueError, match="render_width"):
        gym.make(env_id, render_mode="rgb_array", render_width=10)
    with pytest.raises(ValueError, match="render_mode must be None"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array")


# -- params: what the trim solve replaces is reported and announced --------------------------------
def test_bird_amplitude_replaced_by_the_trim_solve_is_reported_and_announced():
    from flapenv.models.bird import BirdParams

    default = gym.make(flapenv.BIRD_ID).unwrapped
    with pytest.warns(UserWarning, match=r"A_sx.* = 42 deg is replaced.*43\.3\d* deg"):
        env = gym.make(flapenv.BIRD_ID, params=BirdParams().with_amplitude(42.0)).unwrapped
    t = env.task
    flown = t.trim.inputs["A_sx"]
    # what is flown, the task's trim inputs and the flier's parameters agree
    assert t.u_trim[0] == flown == t.flier.u_nominal[0] == t.flier.params.gait.shoulder_z.amplitude
    assert default.task.flier.u_nominal[0] == flown  # also without params
    np.testing.assert_array_equal(t.flier.u_nominal, t.u_trim)
    # the same flight as the default env
    o1, _ = env.reset(seed=4)
    o2, _ = default.reset(seed=4)
    a = np.array([0.5, -0.5], np.float32)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(env.step(a)[0], default.step(a)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        gym.make(flapenv.BIRD_ID, params=t.flier.params)  # the flown amplitude: nothing to announce
        gym.make(flapenv.BIRD_ID)
    # a transition task announces the target cycle's amplitude
    with pytest.warns(UserWarning, match=r"bird_descend cycle flies A_sx = 41 deg"):
        env = gym.make(flapenv.BIRD_DESCEND_ID, params=BirdParams().with_amplitude(42.0)).unwrapped
    assert env.task.flier.u_nominal[0] == env.task.u_trim[0] == env.task.trim.inputs["A_sx"]


def test_hawkmoth_params_are_flown_as_given():
    from flapenv.models.hawkmoth import HawkmothParams

    p = HawkmothParams()
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        env = gym.make(flapenv.HAWKMOTH_ID, params=p).unwrapped
    assert env.task.flier.params == p
    np.testing.assert_array_equal(env.task.u_trim, [env.task.trim.inputs["U1"], env.task.trim.inputs["U2"]])
    assert "U1, U2" in flapenv.manual("hawkmoth").split("## Parameters and the trim solve")[1]


def test_hawkmoth_flier_reports_the_torque_it_flies():
    for env_id in (flapenv.HAWKMOTH_ID, flapenv.HAWKMOTH_ALTITUDE_ID):
        t = gym.make(env_id).unwrapped.task
        np.testing.assert_array_equal(t.flier.u_nominal, t.u_trim)
        np.testing.assert_array_equal(t.flier.u_nominal, [t.trim.inputs["U1"], t.trim.inputs["U2"]])
        assert abs(t.flier.u_nominal[0] - t.flier.params.U_dagger) > 1e-4  # not the paper's reference U†
        # the flier's default input is the trim: one wingbeat from the cycle's start returns to it
        x0 = t.trim.x[0][None]
        h = t.trim.period / t.trim.n_nodes
        x1 = t.flier.advance(np.array([t.trim.t[0]]), x0, None, h, t.trim.n_nodes).x
        np.testing.assert_allclose(x1[0], t.trim.x[-1], rtol=0, atol=1e-6)
    assert "u_nominal`` reports it" in flapenv.manual("hawkmoth")


@pytest.mark.parametrize("make", ["scalar", "vector"])
@pytest.mark.parametrize("kw, match", [
    ({"gust_schedule": {"first": 5.0}}, r"first = 5 s, after the episode ends at 1\.52091 s \(160 decisions of "
                                        r"0\.0095057 s\): none of its 4 gusts"),
    ({"gust_schedule": {"duration": 1e-4, "spacing": 0.3}}, r"duration 0\.0001 s is shorter than one integration "
                                                            r"step \(0\.000316"),
    ({"gust": {"duration": 1e-4, "start": 0.0}}, r"gust duration 0\.0001 s is shorter"),
    ({"gust": {"start": 2.0}}, r"gust start 2 s begins after the episode ends at 1\.52"),
    ({"gust": {"start_range": (1.6, 2.0)}}, r"start_range \(1\.6, 2\.0\) s begins after"),
])
def test_gusts_that_would_never_be_felt_are_refused(make, kw, match):
    with pytest.raises(ValueError, match=match):
        if make == "scalar":
            gym.make(flapenv.HAWKMOTH_ID, **kw)
        else:
            gym.make_vec(flapenv.HAWKMOTH_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)


def test_gust_checks_use_the_vector_envs_episode_length():
    late = {"gust": {"start": 2.0, "duration": 0.1}}
    gym.make_vec(flapenv.HAWKMOTH_ID, num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=400,
                 **late)  # 3.8 s episodes feel it
    gym.make_vec(flapenv.HAWKMOTH_ID, num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=None,
                 **late)  # no limit
    gym.make(flapenv.HAWKMOTH_ID, gust_schedule={"count": 8})  # the first five of eight gusts are felt
    gym.make_vec(flapenv.HAWKMOTH_GUSTS_ID, num_envs=1, vectorization_mode="vector_entry_point",
                 max_episode_steps=12)  # a short episode still feels its first gust
    gym.make(flapenv.HAWKMOTH_GUSTS_ID)  # the shipped schedules fit their episodes
    gym.make(flapenv.BIRD_GUSTS_ID)


def test_width_and_height_as_gymnasiums_mujoco_envs_name_them():
    env = gym.make(flapenv.HAWKMOTH_ID, render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    assert env.render().shape == (240, 320, 3)
    env = gym.make(flapenv.HAWKMOTH_ID, render_mode="rgb_array", render_width=320, render_height=240)
    env.reset(seed=0)
    assert env.render().shape == (240, 320, 3)
    with pytest.raises(ValueError, match="width=320 and render_width=400 disagree"):
        gym.make(flapenv.HAWKMOTH_ID, width=320, render_width=400)
    with pytest.raises(ValueError, match="height"):
        gym.make(flapenv.HAWKMOTH_ID, height=10)
    assert "``width``/``height``" in flapenv.manual("bird")


def test_out_of_range_actions_are_clipped_and_the_manual_says_so(regulation_id):
    a, b = gym.make(regulation_id), gym.make(regulation_id)
    a.reset(seed=1)
    b.reset(seed=1)
    oa, ra, *_, ia = a.step(np.array([3.0, -7.0], np.float32))
    ob, rb, *_ = b.step(np.array([1.0, -1.0], np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb and ia["constraint_margin"][-2:].tolist() == [-2.0, -6.0]
    text = flapenv.manual(regulation_id)
    assert "Actions outside ``[-1, 1]`` are clipped to it" in text


def test_compile_notice_only_when_a_kernel_is_not_cached(tmp_path):
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
    env = dict(os.environ, PYTHONPATH=root)
    e = gym.make(flapenv.HAWKMOTH_ID)  # compiled and cached by this process if it was not
    e.reset(seed=0)
    e.step(np.zeros(2, np.float32))
    warm = ("import warnings; warnings.simplefilter('ignore')\n"
            "import numpy as np, gymnasium as gym, flapenv\n"
            "e = gym.make(flapenv.HAWKMOTH_ID); e.reset(seed=0); e.step(np.zeros(2, np.float32))\n")
    out = subprocess.run([sys.executable, "-c", warm], capture_output=True, text=True, env=env, cwd=root)
    assert out.returncode == 0 and "compiling" not in out.stderr, out.stderr
    # an empty cache: the line, once (the check only reads index files: nothing is compiled here)
    cold = ("import warnings; warnings.simplefilter('ignore')\n"
            "import flapenv.models.hawkmoth, flapenv.models._hawkmoth_numba\n"
            "from flapenv.envs import _kernels\n"
            "_kernels.announce_compile('hawkmoth'); _kernels.announce_compile('hawkmoth')\n")
    out = subprocess.run([sys.executable, "-c", cold], capture_output=True, text=True, cwd=root,
                         env=dict(env, NUMBA_CACHE_DIR=str(tmp_path)))
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("compiling the hawkmoth kernels once") == 1 and out.stderr.count("\n") == 1, out.stderr
    # the env's own kernels compiled first (another flier's env made before): the model's step
    # kernel still announces itself when its module is loaded, on the first step
    after = ("import warnings; warnings.simplefilter('ignore')\n"
             "from flapenv.envs import _kernels\n"
             "_kernels.warm_up(); _kernels.announce_compile('hawkmoth')\n"
             "import sys; print('env kernels ready', file=sys.stderr, flush=True)\n"
             "import flapenv.models._hawkmoth_numba\n")
    out = subprocess.run([sys.executable, "-c", after], capture_output=True, text=True, cwd=root,
                         env=dict(env, NUMBA_CACHE_DIR=str(tmp_path / "after")))
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines[-2:] == ["env kernels ready", lines[-1]] and "compiling the hawkmoth kernels once" in lines[-1], lines
