"""PPO (stable-baselines3) on the flier environments: documented hyper-parameters per env.

Training runs on the native batched vector environment through
:class:`flapenv.envs.sb3.SB3VecEnv` (or SB3's ``make_vec_env`` over the scalar env), wrapped in
``VecNormalize``: the observations are already scaled by the physical deviation scales, but
their spreads still differ by an order of magnitude between the body and the wing states, and
running normalisation of observations and rewards makes one set of PPO settings work for both
fliers.

Saved policies come in pairs, a model and the ``VecNormalize`` statistics it was trained with,
named by one rule (:func:`vecnormalize_path`)::

    model.zip                      <->  vecnormalize.pkl
    best_model.zip                 <->  best_vecnormalize.pkl        (<prefix>_model.zip in general)
    checkpoints/ppo_<N>_steps.zip  <->  checkpoints/ppo_vecnormalize_<N>_steps.pkl   (SB3's naming)

:func:`save_pair` writes both atomically (temporary file + ``os.replace``) and records the
SHA-256 of the model file in the statistics (attribute ``model_sha256``), so that
:func:`load_pair` can refuse statistics that belong to another model. A policy is never loaded
from a run without its statistics: it would silently act on unnormalised observations.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import re
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import flapenv

__all__ = ["PPOConfig", "PPO_CONFIGS", "make_training_env", "make_ppo", "SB3Policy", "vecnormalize_path",
           "resolve_model_path", "save_pair", "load_pair", "write_atomic", "policy_digest", "sha256"]


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters (SB3 names) and environment settings for one env id."""

    n_envs: int = 32
    n_steps: int = 128  # rollout length per env: 32 × 128 = 4096 samples per update
    batch_size: int = 1024
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.98  # horizon ≈ 50 decisions ≈ 12 wingbeats: several e-folds of the unstable mode
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    net_arch: tuple = (64, 64)
    log_std_init: float = -1.5  # exploration noise std 0.22 (≈ 1 % of U†): noise is itself a disturbance
    total_timesteps: int = 300_000  # 100 % success from ≈ 200k on; 3 min on 2 idle cores
    env_kwargs: dict = field(default_factory=dict)

    def ppo_kwargs(self):
        return dict(n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                    learning_rate=self.learning_rate, gamma=self.gamma, gae_lambda=self.gae_lambda,
                    clip_range=self.clip_range, ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm,
                    policy_kwargs=dict(net_arch=list(self.net_arch), log_std_init=self.log_std_init))


PPO_CONFIGS = {
    flapenv.HAWKMOTH_ID: PPOConfig(),
    flapenv.BIRD_ID: PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000),
}


def make_training_env(env_id, n_envs, seed, *, native=True, env_kwargs=None, norm=True):
    """The vectorised training environment (native batched env by default), normalised."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env_kwargs = dict(env_kwargs or {})
    if native:
        from flapenv.envs.sb3 import SB3VecEnv

        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        env = VecMonitor(SB3VecEnv(venv, seed=seed))
    else:
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if norm:
        env = VecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=PPO_CONFIGS.get(env_id, PPOConfig()).gamma)
    return env


def make_ppo(env, config: PPOConfig, seed=0, tensorboard_log=None, verbose=0):
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device="cpu",
               **config.ppo_kwargs())


# ---------------------------------------------------------------------------------------------
# saved model + statistics pairs
# ---------------------------------------------------------------------------------------------
PAIRING = ("model.zip <-> vecnormalize.pkl, <prefix>_model.zip <-> <prefix>_vecnormalize.pkl "
           "(best_model.zip <-> best_vecnormalize.pkl), <prefix>_<N>_steps.zip <-> "
           "<prefix>_vecnormalize_<N>_steps.pkl (checkpoints)")


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_atomic(path, data: bytes):
    """Write ``data`` to ``path`` through a temporary file in the same directory and
    ``os.replace``: readers see the old file or the new one, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def vecnormalize_path(model_path) -> Path:
    """The statistics file that belongs to a saved model (the naming rule in the module doc)."""
    p = Path(model_path)
    stem = p.name[:-4] if p.name.endswith(".zip") else p.name
    if stem == "model":
        name = "vecnormalize.pkl"
    elif stem.endswith("_model"):
        name = stem[: -len("_model")] + "_vecnormalize.pkl"
    elif (m := re.fullmatch(r"(.*)_(\d+)_steps", stem)):
        name = f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl"
    else:
        raise ValueError(f"{p}: not a name the pairing rule knows ({PAIRING})")
    return p.with_name(name)


def resolve_model_path(path) -> Path:
    """A run directory (-> its ``model.zip``) or a model ``.zip``; raises FileNotFoundError."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    elif p.suffix != ".zip" and not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise FileNotFoundError(f"no saved model at {p}")
    return p


def save_pair(model, vecnormalize, model_path, *, write=write_atomic):
    """Save a model and its statistics atomically, the statistics tagged with the model's
    SHA-256. Returns ``(model_sha256, vecnormalize_sha256)``."""
    model_path = Path(model_path)
    buf = io.BytesIO()
    model.save(buf)
    zbytes = buf.getvalue()
    digest = sha256(zbytes)
    missing = object()
    old = vars(vecnormalize).get("model_sha256", missing)
    vecnormalize.model_sha256 = digest  # tag for the pickle only (VecNormalize pickles its __dict__)
    try:
        pbytes = pickle.dumps(vecnormalize)
    finally:
        if old is missing:
            del vecnormalize.model_sha256
        else:
            vecnormalize.model_sha256 = old
    write(vecnormalize_path(model_path), pbytes)
    write(model_path, zbytes)
    return digest, sha256(pbytes)


def load_pair(path, *, env=None, **load_kwargs):
    """Load a saved model and the statistics that belong to it.

    Parameters
    ----------
    path : path-like
        A run directory (its ``model.zip``) or a model ``.zip``.
    env : VecEnv, optional
        Passed to ``PPO.load`` (to continue training).

    Returns
    -------
    model, vecnormalize, info
        ``info`` holds the paths and SHA-256 of both files.

    Raises
    ------
    FileNotFoundError
        No model, or no statistics under the name the pairing rule gives.
    ValueError
        The statistics are tagged with another model's SHA-256.
    """
    from stable_baselines3 import PPO

    mp = resolve_model_path(path)
    vp = vecnormalize_path(mp)
    if not vp.is_file():
        raise FileNotFoundError(
            f"{mp} has no VecNormalize statistics: expected {vp} ({PAIRING}); without them the policy "
            f"would act on unnormalised observations")
    zbytes, pbytes = mp.read_bytes(), vp.read_bytes()
    vn = pickle.loads(pbytes)
    tag = vars(vn).get("model_sha256")  # (getattr recurses on an unpickled VecEnvWrapper lacking venv)
    if tag is not None and tag != sha256(zbytes):
        raise ValueError(f"{vp} belongs to another model than {mp} (its model_sha256 does not match)")
    model = PPO.load(io.BytesIO(zbytes), env=env, device="cpu", **load_kwargs)
    info = {"model": str(mp), "model_sha256": sha256(zbytes), "vecnormalize": str(vp),
            "vecnormalize_sha256": sha256(pbytes), "tagged": tag is not None}
    return model, vn, info


def policy_digest(model) -> str:
    """SHA-256 of the policy parameters (bit-exact; independent of the zip container)."""
    h = hashlib.sha256()
    for k, v in model.policy.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().cpu().numpy().tobytes())
    return h.hexdigest()


class SB3Policy:
    """An SB3 model plus its ``VecNormalize`` statistics, as a ``predict``-policy on raw env
    observations (so it evaluates exactly like the classical controllers)."""

    def __init__(self, model, vecnormalize=None, name="PPO"):
        self.model, self.vn, self.name = model, vecnormalize, name
        self.source = None

    @classmethod
    def load(cls, model_path, vecnormalize_path=None, name="PPO"):
        """Load a model file and, explicitly given, a statistics file (``None``: raw
        observations — only for models trained without ``VecNormalize``)."""
        from stable_baselines3 import PPO

        model = PPO.load(model_path, device="cpu")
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
    def from_run(cls, path, env_id=None, name="PPO"):
        """Load a saved policy with the statistics that belong to it (:func:`load_pair`).

        ``path`` is a run directory (its ``model.zip``) or a model ``.zip``. Refuses a model
        without its statistics, statistics of another model and, when ``env_id`` is given, a
        model trained on another environment (recorded ``env_id`` in the run's
        ``summary.json``, or observation/action spaces that differ).
        """
        import json

        model, vn, info = load_pair(path)
        vn.training = False
        vn.norm_reward = False
        pol = cls(model, vn, name)
        pol.source = info["model"]
        if env_id is not None:
            summ = Path(info["model"]).parent / "summary.json"
            if Path(info["model"]).parent.name == "checkpoints":
                summ = Path(info["model"]).parent.parent / "summary.json"
            trained_on = None
            if summ.is_file():
                try:
                    trained_on = json.loads(summ.read_text()).get("env_id")
                except (ValueError, AttributeError):
                    trained_on = None
            if trained_on is not None and trained_on != env_id:
                raise ValueError(f"{info['model']} was trained on {trained_on} (its summary.json), not on {env_id}")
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
