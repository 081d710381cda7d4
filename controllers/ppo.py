"""PPO names of earlier versions; everything lives in :mod:`controllers.rl` now (PPO, SAC and
TD3 configurations, the training environment, saved runs)."""

from .rl import (PPO_CONFIGS, PPOConfig, SB3Policy, load_pair, make_ppo, make_training_env, policy_digest,  # noqa: F401
                 resolve_model_path, save_pair, sha256, vecnormalize_path, write_atomic)

__all__ = ["PPOConfig", "PPO_CONFIGS", "make_training_env", "make_ppo", "SB3Policy", "vecnormalize_path",
           "resolve_model_path", "save_pair", "load_pair", "write_atomic", "policy_digest", "sha256"]
