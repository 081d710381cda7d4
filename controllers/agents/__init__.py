"""Reinforcement-learning agents (stable-baselines3 PPO, SAC, TD3) on the flier environments.

- :mod:`.configs` — the tuned configurations per algorithm and task, ``--set`` overrides;
- :mod:`.builders` — the (normalised, monitored) training environment and fresh models;
- :mod:`.storage` — saved runs: model/statistics pairs, hashes, run directories, ``latest``
  pointers, the lock of a live run;
- :mod:`.policy` — :class:`SB3Policy`, a saved agent as a ``predict``-policy on raw observations;
- :mod:`.training` — ``train.py``'s run (``python train.py``; importable by the sweeps).
"""

from .builders import algo_class, make_model, make_training_env
from .configs import ALGOS, CONFIGS, PPOConfig, SACConfig, TD3Config, config_dict, config_for, with_overrides
from .policy import SB3Policy
from .storage import (PAIRING, RUN_NAME_RE, detect_algo, latest_pointer, load_pair, point_latest, policy_digest,
                      read_pointer, replay_buffer_path, resolve_model_path, run_dir_of, run_metadata, run_name,
                      save_pair, sha256, vecnormalize_path)

__all__ = ["ALGOS", "CONFIGS", "PPOConfig", "SACConfig", "TD3Config", "config_for", "config_dict", "with_overrides",
           "make_training_env", "make_model", "algo_class", "SB3Policy", "PAIRING", "RUN_NAME_RE", "run_name",
           "latest_pointer", "point_latest", "read_pointer", "resolve_model_path", "run_dir_of", "run_metadata",
           "vecnormalize_path", "replay_buffer_path", "save_pair", "load_pair", "detect_algo", "policy_digest",
           "sha256"]
