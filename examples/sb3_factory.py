"""Evaluate a stable-baselines3 model of your own with flapenv's tools: a ``module:factory`` agent.

``python -m controllers.evaluate --agent module:factory`` (and ``controllers.video``) calls
``factory(env_id)`` and evaluates what it returns: any object with ``predict(obs,
deterministic=True) -> (actions, state)`` for a batch of raw observations. This file is such a
factory for a model saved by SB3 itself (``model.save("sac.zip")``), optionally with the
``VecNormalize`` statistics it was trained with (``VecNormalize.save("vecnormalize.pkl")``)::

    FLAPENV_SB3_MODEL=sac.zip python -m controllers.evaluate --env hawkmoth --controllers agents \\
        --no-multipliers --agent mine=examples.sb3_factory:make
    FLAPENV_SB3_MODEL=ppo.zip FLAPENV_SB3_ALGO=ppo FLAPENV_SB3_VECNORMALIZE=vecnormalize.pkl \\
        python -m controllers.evaluate --env bird --controllers agents --agent examples.sb3_factory:make

(run from the repository root, so that ``examples`` is importable). Copy it and change the
paths to taste. For a plain checkpoint the evaluator also takes the file itself: ``--agent
sac.zip --no-normalize`` or ``--agent ppo.zip --vecnormalize vecnormalize.pkl``.

Model files and statistics are pickles: loading one can run any code it holds. Load only files
from sources you trust.
"""

import os
import pickle

import numpy as np
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

ALGOS = {"ppo": PPO, "a2c": A2C, "sac": SAC, "td3": TD3, "ddpg": DDPG}


class NormalizedPolicy:
    """An SB3 model acting on observations normalised by saved ``VecNormalize`` statistics
    (or on raw ones when there are none)."""

    def __init__(self, model, statistics=None, name="SB3 model"):
        self.model, self.statistics, self.name = model, statistics, name

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs, dtype=np.float32)
        if self.statistics is not None:
            obs = self.statistics.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def make(env_id):
    """The model named by ``FLAPENV_SB3_MODEL`` (default ``sac.zip``), of the algorithm
    ``FLAPENV_SB3_ALGO`` (default ``sac``), with the statistics ``FLAPENV_SB3_VECNORMALIZE``
    (default: none), as a policy for ``env_id``."""
    path = os.environ.get("FLAPENV_SB3_MODEL", "sac.zip")
    algo = os.environ.get("FLAPENV_SB3_ALGO", "sac").lower()
    if algo not in ALGOS:
        raise ValueError(f"FLAPENV_SB3_ALGO must be one of {', '.join(ALGOS)}, got {algo!r}")
    model = ALGOS[algo].load(path, device="cpu")
    statistics = None
    stats_path = os.environ.get("FLAPENV_SB3_VECNORMALIZE")
    if stats_path:
        with open(stats_path, "rb") as fh:
            statistics = pickle.load(fh)  # a VecNormalize, as VecNormalize.save wrote it
        statistics.training, statistics.norm_reward = False, False
    return NormalizedPolicy(model, statistics, name=f"{algo.upper()} ({os.path.basename(path)})")
