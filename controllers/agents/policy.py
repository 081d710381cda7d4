"""A trained stable-baselines3 agent as a policy: its model and its ``VecNormalize``
statistics acting on raw env observations, so that it evaluates exactly like the classical
controllers (``predict(obs, state=None, episode_start=None, deterministic=True)``)."""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np

import flapenv  # noqa: F401  (registers the ids)
import flapenv.registry as registry

from .builders import algo_class
from .storage import (check_pair_record, detect_algo, follows_pairing_rule, load_pair, pair_record_path,
                      run_metadata)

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
        """Load the model file and the statistics file named (``None``: raw observations —
        only for models trained without ``VecNormalize``), any SB3 checkpoint whatever its name
        (``model.save("sac.zip")``).

        The files are loaded as named, so they must come from a trusted source (they are
        pickles); when the model has a hash record (:func:`~.storage.pair_record_path`, saved
        with the pairs of ``train.py``), the files are compared with it first and statistics of
        another model are refused with a ValueError.
        """
        model_path = Path(model_path)
        algo = algo or detect_algo(model_path)  # (reads the zip's JSON, unpickles nothing)
        zbytes = model_path.read_bytes()
        pbytes = None if vecnormalize_path is None else Path(vecnormalize_path).read_bytes()
        if pair_record_path(model_path).is_file():
            files = {"model": (model_path, zbytes)}
            if pbytes is not None:
                files["vecnormalize"] = (Path(vecnormalize_path), pbytes)
            check_pair_record(model_path, files)
        model = algo_class(algo).load(io.BytesIO(zbytes), device="cpu")
        vn = None
        if pbytes is not None:
            vn = pickle.loads(pbytes)
            vn.training = False
            vn.norm_reward = False
        pol = cls(model, vn, name or algo.upper())
        pol.source = str(model_path)
        pol.meta = run_metadata(model_path) if follows_pairing_rule(model_path) else {}
        return pol

    @classmethod
    def from_run(cls, path, env_id=None, name=None, *, trust_pickles=False):
        """Load a saved policy with the statistics that belong to it (:func:`load_pair`).

        ``path`` is a run directory, a ``latest`` pointer or a model ``.zip``; any SB3
        algorithm (:func:`detect_algo`). Refuses a model without its statistics, statistics of
        another model and, when ``env_id`` is given, a model trained on another environment
        (recorded ``env_id`` of the run, or observation/action spaces that differ). The files
        are compared with their hash record before they are unpickled; files without one are
        refused unless ``trust_pickles`` (:func:`~.storage.load_pair`).
        """
        env_id = None if env_id is None else registry.task(env_id).id
        model, vn, info = load_pair(path, trust_pickles=trust_pickles)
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
