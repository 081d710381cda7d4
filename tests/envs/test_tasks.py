"""Tasks beyond regulation: the hawkmoth's altitude change and gust schedule, the bird's
climb and descent transitions and gust schedule. The contract (checkers, seeding, scalar == vector,
validation) runs for these ids in test_envs.py and test_env_contract.py; here is their physics:
the target cycles are periodic orbits of the full model with the recorded multipliers, the
observation is the deviation from the target, and the gusts arrive when and as large as
scheduled (that the Floquet-LQR designed around each target reaches it:
tests/controllers/test_task_baselines.py)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv.trimming import AMPLITUDE_CYCLES
from flapenv.envs.disturbances import GustSchedule
from flapenv.cycles import load_trim
from flapenv.envs.control import ControlModel

def _period_residual(task, trim):
    """max |x(T) − x(0)| / scale after one period of the env's own integrator from the cycle's
    first node with its trim inputs held."""
    x1 = task.advance(np.array([trim.t[0]]), trim.x[:1], task.u_trim[None], trim.period / trim.n_nodes, trim.n_nodes)
    return float(np.max(np.abs(x1[0] - trim.x[0]) / task.state_scale))


# -- hawkmoth: altitude change ------------------------------------------------------------------
def test_hawkmoth_equations_do_not_read_the_heave_position():
    """Translation invariance in z, on the compiled model the env integrates: the vector field
    and its Jacobian are bit-for-bit unchanged by a shift of z, and ∂f/∂z = 0."""
    task = gym.make(flapenv.HAWKMOTH_ID).unwrapped.task
    rng = np.random.default_rng(0)
    tr = task.trim
    k = rng.integers(0, tr.n_nodes, 64)
    x = tr.x[k] + rng.normal(size=(64, 6)) * task.state_scale
    t = tr.t[k]
    u = task.u_trim + rng.uniform(-1, 1, (64, 2)) * task.action_scale
    shifted = x.copy()
    shifted[:, 0] += rng.uniform(-0.05, 0.05, 64)
    f0, f1 = task.flier.f(t, x, u), task.flier.f(t, shifted, u)
    np.testing.assert_array_equal(f0, f1)
    J = task.flier.f_and_dfdx(t, x, u)[1]
    assert np.all(J[..., 0] == 0.0)
    assert np.any(f0[:, 0] != 0.0)  # z is not frozen: ż = w


@pytest.mark.parametrize("climb", [0.02, -0.03])
def test_shifted_hover_cycle_is_a_periodic_orbit_with_the_hover_multipliers(climb):
    env = gym.make(flapenv.HAWKMOTH_ALTITUDE_ID, climb_m=climb).unwrapped
    task = env.task
    hover = load_trim("hawkmoth")
    np.testing.assert_allclose(task.trim.x[:, 0], hover.x[:, 0] - climb, rtol=0, atol=1e-15)  # z down: up = −z
    np.testing.assert_array_equal(task.trim.x[:, 1:], hover.x[:, 1:])
    assert _period_residual(task, task.trim) < 1e-6
    # the monodromy measured on the full model about the *shifted* cycle: the hover multipliers
    mu = np.linalg.eigvals(ControlModel.from_task(task, 4).interval_maps().monodromy)
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(hover.multipliers), atol=1e-5)


def test_altitude_observation_is_the_deviation_from_the_target():
    env = gym.make(flapenv.HAWKMOTH_ALTITUDE_ID, climb_m=0.015)
    obs, info = env.reset(seed=0, options={"perturbation": 0.0})
    assert obs[0] == pytest.approx(1.5, abs=1e-6)  # 1.5 cm below the target, scale 1 cm
    np.testing.assert_allclose(obs[1:6], 0.0, atol=1e-6)
    for _ in range(8):  # zero action: the flier stays on the hover cycle, 1.5 cm from the target
        obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert not term and not info["is_success"]
    assert info["deviation"][0] == pytest.approx(0.015, abs=1e-9)
    assert np.max(np.abs(info["deviation"][1:]) / env.unwrapped.core.scale[1:]) < 1e-5
    assert r == pytest.approx(math.exp(-0.5 * 1.5 ** 2), rel=1e-6)


@pytest.mark.parametrize("climb, err", [(0.05, ValueError), (-0.031, ValueError), (float("nan"), ValueError),
                                        ("2 cm", TypeError), (True, TypeError)])
def test_climb_validated(climb, err):
    with pytest.raises(err, match=r"climb_m .*0\.03"):
        gym.make(flapenv.HAWKMOTH_ALTITUDE_ID, climb_m=climb)


# -- gust schedule ------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, err, match", [
    (dict(count=0), ValueError, "count"), (dict(count=2.0), TypeError, "count"),
    (dict(amplitude_range=(1.0, 0.5)), ValueError, "amplitude_range"),
    (dict(amplitude_range=1.0), TypeError, "amplitude_range"),
    (dict(duration=0.4, spacing=0.3), ValueError, "spacing"), (dict(duration=-1.0), ValueError, "duration"),
    (dict(first=-0.1), ValueError, "first"), (dict(random_sign="yes"), TypeError, "random_sign"),
    (dict(direction="sideways"), ValueError, "direction"),
])
def test_gust_schedule_validated(kw, err, match):
    with pytest.raises(err, match=match):
        GustSchedule(**kw)


def test_gust_schedule_draws_non_overlapping_gusts_of_the_scheduled_size():
    gs = GustSchedule(count=3, amplitude_range=(0.2, 0.6), duration=0.1, spacing=0.25, first=0.05)
    U = np.random.default_rng(3).random((5, gs.n_uniforms))
    starts, amps = gs.draw(U)
    t = np.linspace(0.0, gs.end + 0.1, 20001)
    w = gs.wind(np.broadcast_to(t, (5, t.size)), starts, amps)[..., 1]  # vertical
    assert np.all(gs.wind(np.broadcast_to(t, (5, t.size)), starts, amps)[..., 0] == 0.0)
    for b in range(5):
        for i in range(3):
            lo = 0.05 + i * 0.25
            assert lo <= starts[b, i] <= lo + 0.25 - 0.1  # inside its own window
            inside = (t >= starts[b, i]) & (t <= starts[b, i] + 0.1)
            peak = w[b, inside][np.argmax(np.abs(w[b, inside]))]
            assert peak == pytest.approx(amps[b, i], rel=1e-6)  # the 1 − cos peak is A
            assert 0.2 <= abs(amps[b, i]) <= 0.6
        busy = np.zeros(t.size, bool)
        for i in range(3):
            busy |= (t >= starts[b, i]) & (t <= starts[b, i] + 0.1)
        assert np.all(w[b, ~busy] == 0.0)  # calm between the gusts
    assert np.any(amps < 0) and np.any(amps > 0)  # random signs


def test_gust_schedule_env_is_calm_until_the_first_gust_and_seeded():
    env = gym.make(flapenv.HAWKMOTH_GUSTS_ID)
    core = env.unwrapped.core
    env.reset(seed=4, options={"perturbation": 0.0})
    starts = core.sched_start[0].copy()
    env.reset(seed=4)
    np.testing.assert_array_equal(core.sched_start[0], starts)
    env.reset(seed=5)
    assert not np.array_equal(core.sched_start[0], starts)
    env.reset(seed=4, options={"perturbation": 0.0})
    devs, t = [], []
    for _ in range(40):
        _, _, term, _, info = env.step(np.zeros(2, np.float32))
        devs.append(np.max(np.abs(info["deviation"]) / core.scale))
        t.append(core.t_episode[0])
        if term:
            break
    devs, t = np.array(devs), np.array(t)
    assert np.all(devs[t <= starts[0]] < 1e-5)  # nothing before the first onset
    assert np.max(devs) > 1e-2  # the gusts push the hawkmoth off the cycle
    with pytest.raises(ValueError, match="gust_schedule"):
        gym.make(flapenv.HAWKMOTH_GUSTS_ID, gust_schedule={"direction": "horizontal"})


# -- bird: climb / descent cycles ---------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(AMPLITUDE_CYCLES))
def test_amplitude_cycles_are_periodic_orbits_with_their_recorded_multipliers(name):
    target = "climb" if name == "bird_climb" else "descend"
    task = gym.make(flapenv.BIRD_CLIMB_ID, target=target).unwrapped.task
    tc = task.trim
    assert tc is not None and tc.validate() is None and tc.n_nodes == 160
    assert math.degrees(tc.inputs["A_sx"]) == pytest.approx(AMPLITUDE_CYCLES[name], abs=1e-12)
    assert _period_residual(task, tc) < 1e-6
    # the multipliers re-measured on the env's integrator (central differences) = the recorded ones
    mu = np.linalg.eigvals(ControlModel.from_task(task, 1).interval_maps().monodromy)
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(tc.multipliers), atol=1e-5)
    # it climbs / descends: mean vertical speed over the cycle, u sinθ − w cosθ (up positive)
    x = tc.x[:-1]
    climb_rate = float(np.mean(x[:, 0] * np.sin(x[:, 3]) - x[:, 1] * np.cos(x[:, 3])))
    assert (climb_rate > 0.05) if target == "climb" else (climb_rate < -0.05), climb_rate
    assert abs(climb_rate - tc.meta["mean_W_ff"]) < 1e-3
    level = load_trim("bird")
    assert abs(np.mean(level.x[:-1, 0] * np.sin(level.x[:-1, 3]) - level.x[:-1, 1] * np.cos(level.x[:-1, 3]))) < 1e-6


def test_climb_starts_on_level_flight_and_observes_the_target():
    env = gym.make(flapenv.BIRD_CLIMB_ID)
    core = env.unwrapped.core
    level, climb = load_trim("bird"), load_trim("bird_climb")
    obs, info = env.reset(seed=2, options={"perturbation": 0.0})
    k = int(core.k[0])
    np.testing.assert_array_equal(core.x[0], level.x[k])
    np.testing.assert_allclose(obs[:4], (level.x[k] - climb.x[k]) / core.scale, rtol=1e-6)
    start = np.sqrt(np.sum(core.weights * ((level.x[:-1] - climb.x[:-1]) / core.scale) ** 2, axis=1))
    assert np.all(start > 2.5 * 0.5)  # the start lies outside the success radius at every phase
    # the action is centred on the target's amplitude; the level amplitude is inside its range
    a_level = (level.inputs["A_sx"] - climb.inputs["A_sx"]) / env.unwrapped.task.action_scale[0]
    assert -1 < a_level < -0.5
    obs, r, term, trunc, info = env.step(np.array([a_level, 0.0], np.float32))  # hold level flight
    k = int(core.k[0])
    np.testing.assert_allclose(info["deviation"], level.x[k] - climb.x[k], atol=1e-6)
    with pytest.raises(ValueError, match="amplitude_range_deg must cover"):
        gym.make(flapenv.BIRD_CLIMB_ID, amplitude_range_deg=2.0)  # the offset is 2.18 deg
    with pytest.raises(ValueError, match="target"):
        gym.make(flapenv.BIRD_CLIMB_ID, target="up")


# -- the descent as its own id: one declaration ----------------------------------------------------
def test_descend_id_is_the_climb_task_with_the_descend_target():
    a = gym.make(flapenv.BIRD_DESCEND_ID)
    b = gym.make(flapenv.BIRD_CLIMB_ID, target="descend")
    assert a.unwrapped.task.cycle == b.unwrapped.task.cycle == "bird_descend"
    np.testing.assert_array_equal(a.unwrapped.task.trim.x, load_trim("bird_descend").x)
    assert gym.spec(flapenv.BIRD_DESCEND_ID).max_episode_steps == gym.spec(flapenv.BIRD_CLIMB_ID).max_episode_steps
    rng = np.random.default_rng(0)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    for _ in range(20):
        act = rng.uniform(-1, 1, 2).astype(np.float32)
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
    va = gym.make_vec(flapenv.BIRD_DESCEND_ID, num_envs=3, vectorization_mode="vector_entry_point")
    vb = gym.make_vec(flapenv.BIRD_CLIMB_ID, num_envs=3, vectorization_mode="vector_entry_point", target="descend")
    np.testing.assert_array_equal(va.reset(seed=1)[0], vb.reset(seed=1)[0])
    act = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
    np.testing.assert_array_equal(va.step(act)[0], vb.step(act)[0])
    text = flapenv.manual(flapenv.BIRD_DESCEND_ID)
    assert "41.0°" in text and "45.5°" not in text and '``target="climb"``' not in text
    assert "fixed by this id: ``target='descend'``" in text
