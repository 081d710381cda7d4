"""The native vector Gymnasium environment of every declared task (one compiled call per step)."""

from __future__ import annotations

from typing import Optional

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import checks, registry
from ..models._threads import resolve_threads
from .config import check_action, check_gusts, check_seed, make_task_and_config
from .control import ControlModel
from .manual import manual
from .scalar import _task_list, observation_and_action_spaces
from .simulation import FlierCore

__all__ = ["FlierVectorEnv", "AUTORESET_MODES"]

#: ``autoreset_mode`` names -> Gymnasium's modes.
AUTORESET_MODES = {"same_step": AutoresetMode.SAME_STEP, "next_step": AutoresetMode.NEXT_STEP}


#: Value of a step-only info key for a member that did not step (next-step mode's reset step).
_NEUTRAL = {"integration_ok": True, "constraint_margin": 1.0, "constraint_violation": False, "is_success": False}


def parse_autoreset_mode(value) -> AutoresetMode:
    """``"same_step"``/``"next_step"`` or the :class:`~gymnasium.vector.AutoresetMode` member."""
    if isinstance(value, AutoresetMode):
        if value not in AUTORESET_MODES.values():
            raise ValueError(f"autoreset_mode must be one of {tuple(AUTORESET_MODES)} (or AutoresetMode.SAME_STEP / "
                             f"NEXT_STEP), got {value}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"autoreset_mode must be one of {tuple(AUTORESET_MODES)}, got {value!r}")
    return AUTORESET_MODES[checks.choice("autoreset_mode", value.lower(), tuple(AUTORESET_MODES))]


class FlierVectorEnv(VectorEnv):
    """Native vector environment of every declared task: ``num_envs`` fliers stepped in one
    compiled call (``task`` and the other keyword arguments as for :class:`~flapenv.envs.FlierEnv`).

    ``autoreset_mode`` (declared per instance in ``metadata["autoreset_mode"]``):

    ``"same_step"`` (default; :attr:`gymnasium.vector.AutoresetMode.SAME_STEP`)
        A member that terminates or truncates is reset inside the same ``step``; the returned
        observation is the new episode's first one and ``infos["final_obs"]`` /
        ``infos["final_info"]`` (masked by ``infos["_final_obs"]``) hold the last observation and
        info of the finished episode. What stable-baselines3 expects
        (:class:`flapenv.envs.sb3.SB3VecEnv`) and what earlier releases did.
    ``"next_step"`` (:attr:`~gymnasium.vector.AutoresetMode.NEXT_STEP`, Gymnasium's default)
        ``step`` returns a finished member's last observation; the *next* ``step`` resets it
        (its action is ignored) and returns the new episode's first observation with reward 0,
        ``terminated = truncated = False`` and the reset's info (the step's own info keys are
        masked out for it). What the ``gymnasium.wrappers.vector`` observation wrappers
        (``NormalizeObservation``, ``TransformObservation``, ``FlattenObservation``,
        ``DtypeObservation``, ...) and CleanRL-style loops expect:
        ``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point",
        autoreset_mode="next_step")``.

    ``num_threads`` (default 1; ``"auto"``: the cores this process may use) splits the members'
    physics over threads in contiguous blocks; results are bit-identical for any count. One
    thread by default so that SB3, torch or Ray keep control of the cores.

    Both modes run the same episodes: member ``i`` draws the same numbers in the same order.
    ``reset(options={"reset_mask": mask})`` resets only the masked members (``mask``: boolean
    array of shape ``(num_envs,)``). Member ``i`` is seeded with ``seed + i`` (or ``seed[i]``
    for a list), so a ``num_envs = 1`` vector environment reproduces the scalar one step for
    step. ``step`` before the first ``reset`` or after ``close`` raises a RuntimeError.
    """

    metadata = {"render_modes": [], "render_fps": 30, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: Optional[int] = None, render_mode: Optional[str] = None,
                 *, task: str = "hawkmoth", autoreset_mode="same_step", num_threads=1, **arguments):
        spec = registry.task(task)
        mode = parse_autoreset_mode(autoreset_mode)
        num_envs = checks.integer("num_envs", num_envs, lo=1)
        if render_mode is not None:
            raise ValueError("the native vector env does not render (render_mode must be None); render a scalar "
                             "env of the same id instead")
        if max_episode_steps is not None:
            max_episode_steps = checks.integer("max_episode_steps", max_episode_steps, lo=1)
        self.task_spec = spec
        self.task, self.cfg = make_task_and_config(spec, arguments)
        self.num_envs = num_envs
        self.num_threads = resolve_threads(num_threads)
        self.core = FlierCore(self.task, self.cfg, self.num_envs, self.num_threads)
        self.single_observation_space, self.single_action_space = observation_and_action_spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._episode_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._shape = (self.num_envs, self.task.n_action)
        self._state = "new"  # "new" -> "running" -> "closed"
        self.autoreset_mode = mode
        self.metadata = dict(type(self).metadata, autoreset_mode=mode)
        self._pending = np.zeros(self.num_envs, dtype=bool)  # next-step mode: reset at the next step
        check_gusts(self.cfg, self.core, max_episode_steps)

    def control_model(self) -> ControlModel:
        """What a controller designer needs (see :meth:`flapenv.envs.FlierEnv.control_model`)."""
        return ControlModel.from_env(self)

    def manual(self) -> str:
        """The manual of this env's task (:func:`flapenv.envs.manual.manual`)."""
        return manual(self.task_spec.alias)

    def _seeds(self, seed):
        if checks.is_integer(seed):
            check_seed(seed)
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} ints (or None), got {len(seeds)}")
            for s in seeds:
                check_seed(s)
            return seeds
        raise TypeError(f"seed must be None, an int or a list of {self.num_envs} ints, got {type(seed).__name__}")

    def reset(self, *, seed=None, options=None):
        if self._state == "closed":
            raise RuntimeError("reset() on a closed environment")
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must be a boolean array of shape ({self.num_envs},), got dtype "
                                 f"{mask.dtype} and shape {mask.shape}")
            if self._state == "new" and not mask.all():
                raise RuntimeError("the first reset must reset every member (no reset_mask, or all True)")
        opt = self.core.parse_options(options)
        if seed is not None:
            for i, s in enumerate(self._seeds(seed)):
                if mask is None or mask[i]:
                    self._rngs[i] = seeding.np_random(s)[0]
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        self.core.reset_members(idx, [self._rngs[i] for i in idx], opt)
        self._episode_steps[idx] = 0
        self._pending[idx] = False
        self._state = "running"
        _, dev = self.core.observe()
        return self.core.measured(), self._masked(self.core.info_arrays(dev))

    def _masked(self, info):
        """Gymnasium's vector-info convention: every key ``k`` comes with a boolean mask ``_k``."""
        out = dict(info)
        ones = np.ones(self.num_envs, dtype=bool)
        for k in info:
            out["_" + k] = ones
        return out

    def step(self, actions):
        if self._state != "running":
            raise RuntimeError("step() before reset()" if self._state == "new" else "step() on a closed environment")
        a = check_action(self.task, actions, self._shape)
        pending = self._pending
        # a member reset by this step (next-step mode) draws no step noise: its draws stay those
        # of a member reset at the end of its last episode's step (same-step mode)
        live = np.flatnonzero(~pending)
        noise = None
        if self.cfg.turbulence is not None:
            noise = np.zeros((self.num_envs, 2))
            for i in live:
                noise[i] = self._rngs[i].normal(size=2)
        k = self.core.n_normals()
        z = None
        if k:
            z = np.zeros((self.num_envs, k))
            for i in live:
                z[i] = self._rngs[i].normal(size=k)
        obs, rew, term, dev, ok = self.core.step(a, noise, z)
        obs, rew, term = obs.copy(), rew.copy(), term.copy()
        self._episode_steps += 1
        trunc = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            # as Gymnasium's TimeLimit (the scalar env's wrapper): truncated at the limit even if
            # the member also terminated, so that scalar and vector report the same flags
            trunc = self._episode_steps >= self.max_episode_steps
        infos = self._masked(self.core.info_arrays(dev, stepped=True))
        infos["integration_ok"], infos["_integration_ok"] = ok, np.ones(self.num_envs, bool)
        if pending.any():  # next-step mode: these members start their new episode now
            idx = np.flatnonzero(pending)
            stepped = [key for key in infos if not key.startswith("_")]
            self._reset_now(idx, obs, infos)
            rew[idx] = 0.0
            term[idx] = trunc[idx] = False
            for key in stepped:  # the step's own keys are not this member's: masked, neutral values
                if key not in ("phase", "wingbeat", "deviation", "floquet_coordinates"):
                    infos["_" + key] = infos["_" + key] & ~pending
                    infos[key] = infos[key].copy()
                    infos[key][idx] = _NEUTRAL.get(key, 0)
            self._pending = np.zeros(self.num_envs, dtype=bool)
        done = term | trunc
        if done.any():
            idx = np.flatnonzero(done)
            if self.autoreset_mode == AutoresetMode.NEXT_STEP:
                self._pending = done.copy()
                return obs, rew, term, trunc, infos
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if not k.startswith(("final", "_"))}
            infos["final_info"].update({"_" + k: done.copy() for k in list(infos["final_info"])})
            infos["_final_info"] = done.copy()
            self._reset_now(idx, obs, infos)
        return obs, rew, term, trunc, infos

    def _reset_now(self, idx, obs, infos):
        """Reset members ``idx`` (their own generators, the default options) and put their first
        observations and infos (phase etc.) into ``obs`` and ``infos`` in place."""
        self.core.reset_members(idx, [self._rngs[i] for i in idx], None)
        self._episode_steps[idx] = 0
        _, dev = self.core.observe(idx)
        obs[idx] = self.core.measured(idx)
        for k, v in self.core.info_arrays(dev, idx).items():
            infos[k] = infos[k].copy()
            infos[k][idx] = v

    def render(self):
        return None

    def close_extras(self, **kwargs):
        self._state = "closed"


FlierVectorEnv.__doc__ += _task_list()
