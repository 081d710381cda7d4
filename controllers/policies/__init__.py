"""Policies with the interface of a stable-baselines3 model's ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (action, state)``; they read observations through
the :class:`~flapenv.envs.control.ControlModel`'s layout."""

from .linear import LinearPolicy
from .lqi import LQIPolicy
from .memory import EpisodeState
from .mpc import MPCPolicy
from .zero import ZeroPolicy

__all__ = ["LinearPolicy", "ZeroPolicy", "LQIPolicy", "MPCPolicy", "EpisodeState"]
