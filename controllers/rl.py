"""Deprecated: the RL configurations, training environment, run storage and ``SB3Policy`` live
in :mod:`controllers.agents` (``configs``, ``builders``, ``storage``, ``policy``). Every name of
this module still resolves there, with a ``DeprecationWarning``, for one release."""

from __future__ import annotations

import importlib
import warnings

_MOVED = {
    **{n: "controllers.agents.configs" for n in ("ALGOS", "PPOConfig", "SACConfig", "TD3Config", "CONFIGS",
                                                 "config_for", "with_overrides", "config_dict")},
    **{n: "controllers.agents.builders" for n in ("make_training_env", "make_model", "algo_class")},
    **{n: "controllers.agents.storage" for n in ("RUN_NAME_RE", "run_name", "latest_pointer", "point_latest",
                                                 "read_pointer", "resolve_model_path", "run_dir_of", "run_metadata",
                                                 "PAIRING", "sha256", "vecnormalize_path", "replay_buffer_path",
                                                 "save_pair", "load_pair", "detect_algo", "policy_digest")},
    "SB3Policy": "controllers.agents.policy",
    "write_atomic": "flapenv.jsonio",
}
_RENAMED = {"strict_json": ("flapenv.jsonio", "jsonable")}


def _make_ppo(env, config, seed=0, tensorboard_log=None, verbose=0):
    make_model = importlib.import_module("controllers.agents.builders").make_model
    return make_model("ppo", env, config, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose)


def __getattr__(name):
    if name in _MOVED:
        where, attr = _MOVED[name], name
    elif name in _RENAMED:
        where, attr = _RENAMED[name]
    elif name == "PPO_CONFIGS":
        warnings.warn("controllers.rl.PPO_CONFIGS is deprecated; use controllers.agents.CONFIGS['ppo']",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module("controllers.agents.configs").CONFIGS["ppo"]
    elif name == "make_ppo":
        warnings.warn("controllers.rl.make_ppo is deprecated; use controllers.agents.make_model('ppo', ...)",
                      DeprecationWarning, stacklevel=2)
        return _make_ppo
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"controllers.rl.{name} is deprecated; use {where}.{attr}", DeprecationWarning, stacklevel=2)
    return getattr(importlib.import_module(where), attr)
