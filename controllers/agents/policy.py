"""A trained stable-baselines3 agent as a policy: its model and its ``VecNormalize``
statistics acting on raw env observations, so that it evaluates exactly like the classical
controllers (``predict(obs, state=None, episode_start=None, deterministic=True)``)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np

import flapenv  # noqa: F401  (registers the ids)
import flapenv.registry as registry

from .builders import algo_class
from .storage import detect_algo, load_pair, run_metadata

__all__ = ["SB3Policy"]


class SB3Policy:
    """An SB3 model plus its ``VecNormalize`` statistics, as a ``predict``-policy on raw env
    observations (so it evaluates exactly like the classical controllers)."""

    def __init__(self, model, vecnormalize=None, name=None):
        self.model, self.vn = model, vecnormalize
        self.name = name or type(model).__name__
        self.source = None
        self.algo = type(model).__name__.lower()
        self.meta = {}

    @classmethod
    def load(cls, model_path, vecnormalize_path=None, name=None, algo=None):
        """Load a model file and, explicitly given, a statistics file (``None``: raw
        observations — only for models trained without ``VecNormalize``)."""
        algo = algo or detect_algo(model_path)
        model = algo_class(algo).load(model_path, device="cpu")
        vn = None
        if vecnormalize_path is not None:
            with open(vecnormalize_path, "rb") as fh:
                vn = pickle.load(fh)
            vn.training = False
            vn.norm_reward = False
        pol = cls(model, vn, name)
        pol.source = str(model_path)
        return pol

    @classmethod
    def from_run(cls, path, env_id=None, name=None):
        """Load a saved policy with the statistics that belong to it (:func:`load_pair`).

        ``path`` is a run directory, a ``latest`` pointer or a model ``.zip``; any SB3
        algorithm (:func:`detect_algo`). Refuses a model without its statistics, statistics of
        another model and, when ``env_id`` is given, a model trained on another environment
        (recorded ``env_id`` of the run, or observation/action spaces that differ).
        """
        env_id = None if env_id is None else registry.task(env_id).id
        model, vn, info = load_pair(path)
        vn.training = False
        vn.norm_reward = False
        pol = cls(model, vn, name or info["algo"].upper())
        pol.source = info["model"]
        pol.meta = run_metadata(info["model"])
        if env_id is not None:
            trained_on = pol.meta.get("env_id")
            if trained_on is not None and trained_on != env_id:
                raise ValueError(f"{info['model']} was trained on {trained_on} (its run's summary), not on {env_id}")
            env = gym.make(env_id)
            try:
                pol.check_compatible(env.observation_space, env.action_space, env_id)
            finally:
                env.close()
        return pol

    def check_compatible(self, observation_space, action_space, env_id="the environment"):
        """Raise ValueError naming the mismatch when the model's spaces are not the env's."""
        for what, mine, theirs in (("observation", self.model.observation_space, observation_space),
                                   ("action", self.model.action_space, action_space)):
            if tuple(mine.shape) != tuple(theirs.shape):
                src = f"{self.source}: " if self.source else ""
                raise ValueError(f"{src}{self.name} model has {what} shape {tuple(mine.shape)} but {env_id} has "
                                 f"{tuple(theirs.shape)}: a model trained on another environment?")
        if self.vn is not None and tuple(self.vn.observation_space.shape) != tuple(observation_space.shape):
            raise ValueError(f"{self.name}: VecNormalize statistics have observation shape "
                             f"{tuple(self.vn.observation_space.shape)} but {env_id} has {tuple(observation_space.shape)}")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs, dtype=np.float32)
        if self.vn is not None:
            o = self.vn.normalize_obs(o)
        return self.model.predict(o, state=state, episode_start=episode_start, deterministic=deterministic)
