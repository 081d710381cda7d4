"""Members split over threads: bit-identical results for any thread count, checked arguments."""

import multiprocessing as mp
import sys

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv.models._threads import MIN_BLOCK, available_cores, for_blocks, n_blocks, resolve_threads
from flapenv.models.protocol import Mods

N = 5 * MIN_BLOCK + 3  # blocks of unequal length for 2 and 3 threads


def _task(env_id):
    env = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point")
    return env.unwrapped.task


@pytest.mark.parametrize("env_id", [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID])
def test_advance_is_bit_identical_for_any_thread_count(env_id):
    task = _task(env_id)
    flier, tr = task.flier, task.trim
    rng = np.random.default_rng(3)
    k = rng.integers(0, tr.n_nodes, N)
    h = tr.period / tr.n_nodes
    t0 = tr.t[0] + h * k
    # around the cycle, a few members far off (they diverge and are frozen: ok False)
    x = tr.x[k] * (1 + 0.05 * rng.standard_normal((N, tr.x.shape[1])))
    x[:4] *= 50.0
    u = task.u_trim + 0.2 * np.abs(task.u_trim) * rng.uniform(-1, 1, (N, 2))
    n_steps = 6
    wind = 0.3 * rng.standard_normal((N, n_steps, 2))
    mods = Mods(rng.uniform(0.9, 1.1, N), rng.uniform(0.9, 1.1, N))
    ref = flier.advance(t0, x, u, h, n_steps, wind=wind, mods=mods)
    assert ref.ok[4:].all()  # the comparison below is not all frozen members
    assert n_blocks(N, 2) == 2 and n_blocks(N, 3) == 3  # the runs below really are cut
    for threads in (2, 3, "auto"):
        r = flier.advance(t0, x, u, h, n_steps, wind=wind, mods=mods, num_threads=threads)
        np.testing.assert_array_equal(r.x, ref.x)
        np.testing.assert_array_equal(r.ok, ref.ok)
    raw = flier.advance_raw(np.ascontiguousarray(t0), np.ascontiguousarray(x), np.ascontiguousarray(u), h, n_steps,
                            wind, mods.mass_scale, mods.inertia_scale, 3)
    np.testing.assert_array_equal(raw[0], ref.x)


@pytest.mark.parametrize("env_id", flapenv.ENV_IDS)
def test_vector_env_trajectories_equal_across_thread_counts(env_id):
    def run(threads):
        env = gym.make_vec(env_id, num_envs=2 * MIN_BLOCK + 1, vectorization_mode="vector_entry_point",
                           num_threads=threads)
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(30):
            obs, rew, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out += [obs, rew, term, trunc]
        env.close()
        return out

    assert n_blocks(2 * MIN_BLOCK + 1, 2) == 2  # two blocks on two threads, not one
    ref = run(1)
    for a, b in zip(run(2), ref):
        np.testing.assert_array_equal(a, b)


def test_num_threads_is_checked():
    assert resolve_threads("auto") == available_cores() >= 1
    assert resolve_threads(np.int64(2)) == 2
    for bad in (0, -1):
        with pytest.raises(ValueError, match="num_threads"):
            resolve_threads(bad)
    with pytest.raises(ValueError, match="num_threads"):
        resolve_threads("all")
    for bad in (2.0, True, None):
        with pytest.raises(TypeError, match="num_threads"):
            resolve_threads(bad)
    with pytest.raises(ValueError, match="num_threads"):
        gym.make_vec(flapenv.HAWKMOTH_ID, num_envs=2, vectorization_mode="vector_entry_point", num_threads=0)


def test_blocks_cover_the_batch_once_and_errors_surface():
    seen = np.zeros(N, int)

    def mark(lo, hi):
        seen[lo:hi] += 1

    for threads in (1, 2, 3, 7):
        seen[:] = 0
        for_blocks(N, threads, mark)
        assert (seen == 1).all()

    def fail(lo, hi):
        if lo > 0:
            raise RuntimeError("block failed")

    with pytest.raises(RuntimeError, match="block failed"):
        for_blocks(N, 3, fail)


def _blocks_in_child(q):
    seen = np.zeros(N, int)

    def mark(lo, hi):
        seen[lo:hi] += 1

    for_blocks(N, 3, mark)
    q.put(bool((seen == 1).all()))


@pytest.mark.skipif(sys.platform != "linux", reason="fork start method")
def test_a_forked_child_gets_its_own_threads():
    import time

    for _ in range(5):  # the parent's pool exists before the fork, every worker has served ...
        for_blocks(N, 3, lambda lo, hi: time.sleep(0.01))
    time.sleep(0.2)  # ... and is idle: a child reusing the pool would wait for threads it does not have
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_blocks_in_child, args=(q,))
    p.start()
    p.join(timeout=30)
    if p.exitcode is None:
        p.kill()
    assert p.exitcode == 0 and q.get(timeout=5), "the child's blocks did not run"
