"""stable-baselines3 agents (PPO, SAC, TD3) on the flier environments: documented
hyper-parameters per algorithm and env, the training environment, and saved runs.

Training runs on the native batched vector environment through
:class:`flapenv.envs.sb3.SB3VecEnv` (or SB3's ``make_vec_env`` over the scalar env), wrapped in
``VecMonitor`` (episode return, length and ``is_success``) and ``VecNormalize``. The
observations are already scaled by the physical deviation scales, but their spreads still differ
by an order of magnitude between the body and the wing states: running normalisation of the
observations makes one set of settings work for both fliers. PPO also normalises its rewards
(running return scale, as in SB3's zoo); SAC and TD3 do not (their replay buffer keeps raw
observations and rewards and normalises the observations when it samples; the per-step reward,
``exp(-cost / 2) - effort``, is O(1) already).

Saved policies come in pairs, a model and the ``VecNormalize`` statistics it was trained with,
named by one rule (:func:`vecnormalize_path`)::

    model.zip                       <->  vecnormalize.pkl
    best_model.zip                  <->  best_vecnormalize.pkl       (<prefix>_model.zip in general)
    checkpoints/<algo>_<N>_steps.zip <-> checkpoints/<algo>_vecnormalize_<N>_steps.pkl  (SB3's naming)

SAC and TD3 also keep their replay buffer beside ``model.zip`` (``replay_buffer.pkl``), so that
an interrupted run resumes with the data it had. :func:`save_pair` writes the files atomically
(temporary file + ``os.replace``) and records the SHA-256 of the model file in the statistics
and in the replay buffer (attribute ``model_sha256``), so that :func:`load_pair` can refuse files
that belong to another model. A policy is never loaded from a run without its statistics: it
would silently act on unnormalised observations.

Run directories made by ``train.py`` are named ``<env>__<algo>__s<seed>__<YYYYmmdd-HHMMSS>`` and
``<env>__<algo>/latest`` points at the last one that saved a model (a symlink, or a one-line
text file holding the relative path where symlinks are not available);
:func:`resolve_model_path` accepts a run directory, such a pointer, the directory holding it,
or a model ``.zip``.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import pickle
import re
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import flapenv

__all__ = ["ALGOS", "PPOConfig", "SACConfig", "TD3Config", "CONFIGS", "PPO_CONFIGS", "config_for", "with_overrides",
           "make_training_env", "make_model", "make_ppo", "algo_class", "detect_algo", "SB3Policy",
           "vecnormalize_path", "replay_buffer_path", "resolve_model_path", "run_dir_of", "run_metadata",
           "run_name", "RUN_NAME_RE", "latest_pointer", "point_latest", "read_pointer", "save_pair",
           "load_pair", "write_atomic", "policy_digest", "sha256", "strict_json"]

#: the algorithms ``train.py`` trains (``detect_algo`` also recognises A2C and DDPG models)
ALGOS = ("ppo", "sac", "td3")


# ---------------------------------------------------------------------------------------------
# configurations
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (SB3 names) and run settings for one env id."""

    algo = "ppo"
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
    total_timesteps: int = 300_000  # 100 % success from 100k on, cost 33 -> 1.7 at 300k; ≈ 0.4 min on 2 cores
    eval_freq: int = 100_000  # periodic evaluation (100 seeded episodes) every this many steps
    checkpoint_freq: int = 200_000
    env_kwargs: dict = field(default_factory=dict)

    def sb3_kwargs(self):
        return dict(n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                    learning_rate=self.learning_rate, gamma=self.gamma, gae_lambda=self.gae_lambda,
                    clip_range=self.clip_range, ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm,
                    policy_kwargs=dict(net_arch=list(self.net_arch), log_std_init=self.log_std_init))

    ppo_kwargs = sb3_kwargs  # the name of earlier versions


def _off_policy_kwargs(cfg):
    """The SB3 arguments SAC and TD3 share."""
    return dict(learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
                batch_size=cfg.batch_size, tau=cfg.tau, gamma=cfg.gamma, train_freq=cfg.train_freq,
                gradient_steps=cfg.gradient_steps, policy_kwargs=dict(net_arch=list(cfg.net_arch)))


@dataclass(frozen=True)
class SACConfig:
    """SAC hyper-parameters (SB3 names) and run settings for one env id.

    Off-policy learning on 2 CPU cores is bound by the gradient steps (a few ms each for two
    256 × 256 critics and the actor at batch 256), not by the simulation: 8 members of the native
    vector env collect in parallel (decorrelated data at almost no cost), one vector step (8
    transitions) is followed by 2 updates, 0.25 updates per transition — the learning rate is
    raised to 1e-3 to make up for it. Short runs (a few hundred episodes) need no longer horizon
    than PPO's: gamma 0.98.
    """

    algo = "sac"
    n_envs: int = 8
    learning_rate: float = 1e-3  # tried 3e-4: as fast to 100 % success, costlier (3.0 vs 2.1 at 20k steps)
    buffer_size: int = 200_000  # ≥ the whole run: nothing is forgotten, and it stays small to save
    learning_starts: int = 2_000  # uniform random actions first (a dozen episodes)
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.98  # as PPO: ≈ 12 wingbeats of horizon
    train_freq: int = 1  # one vector step (n_envs transitions) ...
    gradient_steps: int = 2  # ... then this many updates
    ent_coef: str | float = "auto"
    net_arch: tuple = (256, 256)  # (128, 128) learns as fast but drifts (cost 12 -> 36 from 20k to 30k steps)
    total_timesteps: int = 50_000  # hawkmoth: 100 % success from ≈ 15k steps on, cost ≈ 2 from 20k
    eval_freq: int = 10_000
    checkpoint_freq: int = 25_000
    env_kwargs: dict = field(default_factory=dict)

    def sb3_kwargs(self):
        return dict(_off_policy_kwargs(self), ent_coef=self.ent_coef)


@dataclass(frozen=True)
class TD3Config:
    """TD3 hyper-parameters (SB3 names) and run settings for one env id; exploration by
    Gaussian action noise of std ``action_noise_std`` (in action units, actions in [-1, 1]).
    Collection and update ratio as :class:`SACConfig`; SB3's learning rate and target
    smoothing."""

    algo = "td3"
    n_envs: int = 8
    learning_rate: float = 1e-3  # 3e-4: steadier early, the same cost (≈ 2.2) at 60k steps
    buffer_size: int = 200_000
    learning_starts: int = 2_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.98
    train_freq: int = 1
    gradient_steps: int = 2
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    action_noise_std: float = 0.1  # 0.05: success lost on the way (100 -> 0 -> 100 %); 0.2: 3-6 × the effort
    net_arch: tuple = (256, 256)
    total_timesteps: int = 60_000  # hawkmoth: 100 % success from ≈ 20k steps on, cost ≈ 2 from 40k
    eval_freq: int = 10_000
    checkpoint_freq: int = 30_000
    env_kwargs: dict = field(default_factory=dict)

    def sb3_kwargs(self):  # (the action noise is made by make_model: it needs the action shape)
        return dict(_off_policy_kwargs(self), policy_delay=self.policy_delay,
                    target_policy_noise=self.target_policy_noise, target_noise_clip=self.target_noise_clip)


#: the tuned configurations, ``CONFIGS[algo][env_id]`` (benchmark: tests/benchmarks/test_rl_bench.py)
CONFIGS = {
    "ppo": {
        flapenv.HAWKMOTH_ID: PPOConfig(),
        flapenv.BIRD_ID: PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000),
        # tasks beyond regulation: each its flier's regulation setting (episodes, scales and
        # action ranges are the same; measured success in the README's task table)
        flapenv.HAWKMOTH_ALTITUDE_ID: PPOConfig(),
        # four gusts per episode: at the hover's 300k steps 22 % success (cost 298); 1M steps
        # (1.4 min on 2 cores): 100 %, cost 12.6 (seed 0, 100 seeded episodes)
        flapenv.HAWKMOTH_GUSTS_ID: PPOConfig(total_timesteps=1_000_000),
        flapenv.BIRD_CLIMB_ID: PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000),
        flapenv.BIRD_GUSTS_ID: PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000),
    },
    "sac": {
        flapenv.HAWKMOTH_ID: SACConfig(),
        # bird: 100 % success from ≈ 10k steps on, cost ≈ 0.4-0.7 from 20k (episodes of 80 decisions)
        flapenv.BIRD_ID: SACConfig(total_timesteps=40_000, checkpoint_freq=20_000),
    },
    "td3": {
        flapenv.HAWKMOTH_ID: TD3Config(),
        # bird: 100 % success from ≈ 5k steps on, cost ≈ 0.55 from 25k
        flapenv.BIRD_ID: TD3Config(total_timesteps=40_000, checkpoint_freq=20_000),
    },
}
PPO_CONFIGS = CONFIGS["ppo"]


def config_for(algo, env_id):
    """The tuned configuration of ``algo`` on ``env_id`` (ValueError naming the choices)."""
    if algo not in CONFIGS:
        raise ValueError(f"algo must be one of {list(CONFIGS)}, got {algo!r}")
    if env_id not in CONFIGS[algo]:
        raise ValueError(f"no {algo} configuration for {env_id!r}: one of {sorted(CONFIGS[algo])}")
    return CONFIGS[algo][env_id]


def _coerce(name, value, default):
    """``value`` (a string from the command line, or a parsed JSON/TOML value) as the type of
    the field's default."""
    kind = type(default)
    if isinstance(value, str) and kind is not str:
        txt = value.strip()
        if kind is tuple:
            value = tuple(int(v) for v in txt.strip("()[]").split(",") if v.strip()) if txt else ()
        elif kind is dict:
            value = json.loads(txt)
        elif isinstance(default, str) or name == "ent_coef":  # "auto" or a number
            try:
                value = float(txt)
            except ValueError:
                value = txt
        else:
            value = float(txt)
    if kind is bool or isinstance(value, bool):
        raise TypeError(f"{name}: booleans are not configuration values")
    if kind is int:
        if not (isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer())):
            raise TypeError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if kind is float:
        if not isinstance(value, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name} must be a number, got {value!r}")
        return float(value)
    if kind is tuple:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, (int, np.integer)) for v in value):
            raise TypeError(f"{name} must be a list of integers (layer widths), got {value!r}")
        return tuple(int(v) for v in value)
    if kind is dict and not isinstance(value, dict):
        raise TypeError(f"{name} must be a dict, got {value!r}")
    return value


_COUNTS = ("n_envs", "n_steps", "batch_size", "n_epochs", "total_timesteps", "train_freq", "gradient_steps",
           "policy_delay")
#: accepted values of the numeric settings (default: >= 0)
_RANGES = {**{k: ((lambda x: x >= 1), ">= 1") for k in _COUNTS},
           "gamma": ((lambda x: 0 < x <= 1), "in (0, 1]"), "tau": ((lambda x: 0 < x <= 1), "in (0, 1]"),
           "gae_lambda": ((lambda x: 0 <= x <= 1), "in [0, 1]"), "learning_rate": ((lambda x: x > 0), "> 0"),
           "clip_range": ((lambda x: x > 0), "> 0"), "max_grad_norm": ((lambda x: x > 0), "> 0"),
           "log_std_init": ((lambda x: True), "finite")}


def with_overrides(cfg, overrides):
    """``cfg`` with some fields replaced: ``overrides`` maps field names to values (strings as
    typed on the command line, ``"64,64"`` for ``net_arch``, JSON for ``env_kwargs``, or
    already-typed values). The dataclass validates nothing else, so the ranges SB3 needs are
    checked here. Raises ValueError/TypeError naming the field and what it accepts."""
    from dataclasses import fields, replace

    names = {f.name for f in fields(cfg)}
    out = {}
    for key, value in dict(overrides or {}).items():
        if key not in names:
            raise ValueError(f"{key!r} is not a {cfg.algo} setting; one of {sorted(names)}")
        try:
            v = _coerce(key, value, getattr(cfg, key))
        except (ValueError, json.JSONDecodeError) as exc:
            raise ValueError(f"{key}: cannot read {value!r} ({exc})") from None
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            ok, rng = _RANGES.get(key, (lambda x: x >= 0, ">= 0"))
            if not (math.isfinite(v) and ok(v)):
                raise ValueError(f"{key} must be {rng}, got {v}")
        out[key] = v
    return replace(cfg, **out)


def config_dict(cfg):
    """A JSON-ready dict of a configuration (with its ``algo``)."""
    d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}
    return {"algo": cfg.algo, **d}


# ---------------------------------------------------------------------------------------------
# environment and model
# ---------------------------------------------------------------------------------------------
def make_training_env(env_id, n_envs, seed, *, native=True, env_kwargs=None, norm=True, norm_reward=True,
                      gamma=None):
    """The vectorised training environment (native batched env by default), monitored
    (``is_success`` recorded per episode) and normalised.

    ``norm_reward``: also scale rewards by a running return std (PPO; not for off-policy
    algorithms). ``gamma``: the discount of that return (default: the env's PPO config).
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env_kwargs = dict(env_kwargs or {})
    if native:
        from flapenv.envs.sb3 import SB3VecEnv

        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        env = VecMonitor(SB3VecEnv(venv, seed=seed), info_keywords=("is_success",))
    else:
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                           monitor_kwargs=dict(info_keywords=("is_success",)))
    if norm:
        if gamma is None:
            gamma = PPO_CONFIGS.get(env_id, PPOConfig()).gamma
        env = VecNormalize(env, norm_obs=True, norm_reward=norm_reward, clip_obs=10.0, gamma=gamma)
    return env


def algo_class(algo):
    """The SB3 class of an algorithm name (``ppo``, ``sac``, ``td3``, ``a2c``, ``ddpg``)."""
    import stable_baselines3 as sb3

    name = algo.upper()
    cls = getattr(sb3, name, None)
    if cls is None:
        raise ValueError(f"unknown stable-baselines3 algorithm {algo!r}")
    return cls


def make_model(algo, env, config, seed=0, tensorboard_log=None, verbose=0):
    """A fresh SB3 model of ``algo`` with ``config`` (a :class:`PPOConfig`,
    :class:`SACConfig` or :class:`TD3Config`) on ``env``."""
    kwargs = config.sb3_kwargs()
    if algo == "td3":
        from stable_baselines3.common.noise import NormalActionNoise

        n = int(np.prod(env.action_space.shape))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), np.full(n, config.action_noise_std))
    return algo_class(algo)("MlpPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose,
                            device="cpu", **kwargs)


def make_ppo(env, config: PPOConfig, seed=0, tensorboard_log=None, verbose=0):
    return make_model("ppo", env, config, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose)


# ---------------------------------------------------------------------------------------------
# run directories and pointers
# ---------------------------------------------------------------------------------------------
#: ``<env>__<algo>__s<seed>__<YYYYmmdd-HHMMSS>`` (``-<k>`` appended when that name is taken)
RUN_NAME_RE = re.compile(r"(?P<env>.+?)__(?P<algo>[a-z0-9]+)__s(?P<seed>\d+)__(?P<stamp>\d{8}-\d{6})(?:-\d+)?")


def run_name(env_alias, algo, seed, stamp):
    return f"{env_alias}__{algo}__s{seed}__{stamp}"


def latest_pointer(root, env_alias, algo) -> Path:
    """``<root>/<env>__<algo>/latest``."""
    return Path(root) / f"{env_alias}__{algo}" / "latest"


def point_latest(pointer, target):
    """Make ``pointer`` point at the directory ``target`` (atomically: a new link renamed over
    the old). A relative symlink where possible, else a text file holding the relative path."""
    pointer, target = Path(pointer), Path(target)
    pointer.parent.mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(target.resolve(), pointer.parent.resolve())
    tmp = pointer.with_name(f".{pointer.name}.{os.getpid()}.tmp")
    try:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        try:
            os.symlink(rel, tmp, target_is_directory=True)
        except (OSError, NotImplementedError):
            tmp.write_text(rel + "\n")
        os.replace(tmp, pointer)
    finally:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()


def read_pointer(path):
    """The run directory a ``latest`` pointer (symlink or text file) names, or None when
    ``path`` is not a pointer."""
    p = Path(path)
    if p.is_symlink():
        return p.resolve()
    if p.is_file() and p.suffix == "" and p.stat().st_size < 4096:
        try:
            rel = p.read_text().strip()
        except (OSError, UnicodeDecodeError):
            return None
        if rel and "\n" not in rel:
            return (p.parent / rel).resolve()
    return None


def resolve_model_path(path) -> Path:
    """The model ``.zip`` a path names: a model ``.zip`` (the suffix may be left off), a run
    directory (its ``model.zip``), a ``latest`` pointer, or a directory holding one
    (``runs/<env>__<algo>``). Raises FileNotFoundError."""
    p = Path(path)
    target = read_pointer(p)
    if target is not None:
        p = target
    elif p.is_dir() and not (p / "model.zip").exists() and (p / "latest").exists():
        p = read_pointer(p / "latest") or p
    if p.is_dir():
        p = p / "model.zip"
    elif p.suffix != ".zip" and not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise FileNotFoundError(f"no saved model at {p}" + (f" (from {path})" if Path(path) != p else ""))
    return p


def run_dir_of(model_path) -> Path:
    """The run directory of a model file (``checkpoints/`` files belong to their parent)."""
    d = Path(model_path).parent
    return d.parent if d.name == "checkpoints" else d


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_metadata(model_path) -> dict:
    """``progress.json`` (kept current) or else ``summary.json`` of the run a model belongs to,
    ``{}`` when there is neither."""
    d = run_dir_of(model_path)
    return _read_json(d / "progress.json") or _read_json(d / "summary.json") or {}


def strict_json(v):
    """JSON-ready copy: numpy scalars/arrays to Python, complex numbers to ``[re, im]``, paths to
    strings, non-finite floats to ``None`` (strict JSON: an undefined value is ``null``)."""
    if isinstance(v, dict):
        return {str(k): strict_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [strict_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return strict_json(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (complex, np.complexfloating)):
        return [strict_json(float(v.real)), strict_json(float(v.imag))]
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, Path):
        return str(v)
    return v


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


def _stem(p: Path):
    return p.name[:-4] if p.name.endswith(".zip") else p.name


def vecnormalize_path(model_path) -> Path:
    """The statistics file that belongs to a saved model (the naming rule in the module doc)."""
    p = Path(model_path)
    stem = _stem(p)
    if stem == "model":
        name = "vecnormalize.pkl"
    elif stem.endswith("_model"):
        name = stem[: -len("_model")] + "_vecnormalize.pkl"
    elif (m := re.fullmatch(r"(.*)_(\d+)_steps", stem)):
        name = f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl"
    else:
        raise ValueError(f"{p}: not a name the pairing rule knows ({PAIRING})")
    return p.with_name(name)


def replay_buffer_path(model_path) -> Path:
    """The replay buffer saved with a model (``model.zip`` <-> ``replay_buffer.pkl``,
    ``<stem>.zip`` <-> ``<stem>_replay_buffer.pkl``)."""
    p = Path(model_path)
    stem = _stem(p)
    return p.with_name("replay_buffer.pkl" if stem == "model" else f"{stem}_replay_buffer.pkl")


def _tagged_pickle(obj, digest):
    """Pickle ``obj`` with ``obj.model_sha256 = digest`` (VecNormalize and the replay buffers
    pickle their ``__dict__``), leaving the live object as it was."""
    missing = object()
    old = vars(obj).get("model_sha256", missing)
    obj.model_sha256 = digest
    try:
        return pickle.dumps(obj)
    finally:
        if old is missing:
            del obj.model_sha256
        else:
            obj.model_sha256 = old


def save_pair(model, vecnormalize, model_path, *, write=write_atomic, replay_buffer=False):
    """Save a model and its statistics atomically, the statistics tagged with the model's
    SHA-256; with ``replay_buffer`` (off-policy models) also the replay buffer, tagged alike.
    Returns ``(model_sha256, vecnormalize_sha256)``."""
    model_path = Path(model_path)
    buf = io.BytesIO()
    model.save(buf)
    zbytes = buf.getvalue()
    digest = sha256(zbytes)
    pbytes = _tagged_pickle(vecnormalize, digest)
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        write(replay_buffer_path(model_path), _tagged_pickle(model.replay_buffer, digest))
    write(vecnormalize_path(model_path), pbytes)
    write(model_path, zbytes)
    return digest, sha256(pbytes)


def _zip_data(model_path):
    try:
        with zipfile.ZipFile(model_path) as z:
            return json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{model_path} is not a stable-baselines3 model file ({exc})") from None


def detect_algo(model_path) -> str:
    """The SB3 algorithm of a saved model, lower case: the run's ``algo`` (``progress.json`` /
    ``summary.json``) when the model belongs to a run, else read from the model file (its
    policy class and the hyper-parameters only that algorithm stores)."""
    algo = run_metadata(model_path).get("algo")
    if algo:
        return str(algo)
    data = _zip_data(model_path)
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    if ".sac." in module:
        return "sac"
    if ".td3." in module:  # DDPG is TD3 without delay and target smoothing
        return "ddpg" if data.get("policy_delay") == 1 and data.get("target_policy_noise") == 0 else "td3"
    if module.endswith("common.policies"):  # ActorCriticPolicy: PPO or A2C
        return "ppo" if "clip_range" in data else "a2c"
    raise ValueError(f"{model_path}: cannot tell which stable-baselines3 algorithm saved it (policy class from "
                     f"{module or 'nowhere'}); supported: PPO, A2C, SAC, TD3, DDPG")


def load_pair(path, *, env=None, algo=None, replay_buffer=False, **load_kwargs):
    """Load a saved model and the statistics that belong to it.

    Parameters
    ----------
    path : path-like
        A run directory, a ``latest`` pointer, or a model ``.zip`` (:func:`resolve_model_path`).
    env : VecEnv, optional
        Passed to ``<Algo>.load`` (to continue training).
    algo : str, optional
        The algorithm (default: :func:`detect_algo`).
    replay_buffer : bool
        Also load the replay buffer saved beside the model, when there is one and it is
        tagged with this model (``info["replay_buffer"]``: its path, or None).

    Returns
    -------
    model, vecnormalize, info
        ``info`` holds the algorithm and the paths and SHA-256 of the files.

    Raises
    ------
    FileNotFoundError
        No model, or no statistics under the name the pairing rule gives.
    ValueError
        The statistics (or the replay buffer) are tagged with another model's SHA-256, or the
        model file is not an SB3 model.
    """
    mp = resolve_model_path(path)
    vp = vecnormalize_path(mp)
    if not vp.is_file():
        raise FileNotFoundError(
            f"{mp} has no VecNormalize statistics: expected {vp} ({PAIRING}); without them the policy "
            f"would act on unnormalised observations")
    algo = algo or detect_algo(mp)
    zbytes, pbytes = mp.read_bytes(), vp.read_bytes()
    vn = pickle.loads(pbytes)
    tag = vars(vn).get("model_sha256")  # (getattr recurses on an unpickled VecEnvWrapper lacking venv)
    if tag is not None and tag != sha256(zbytes):
        raise ValueError(f"{vp} belongs to another model than {mp} (its model_sha256 does not match)")
    model = algo_class(algo).load(io.BytesIO(zbytes), env=env, device="cpu", **load_kwargs)
    info = {"algo": algo, "model": str(mp), "model_sha256": sha256(zbytes), "vecnormalize": str(vp),
            "vecnormalize_sha256": sha256(pbytes), "tagged": tag is not None, "replay_buffer": None}
    rp = replay_buffer_path(mp)
    if replay_buffer and hasattr(model, "replay_buffer") and rp.is_file():
        rb = pickle.loads(rp.read_bytes())
        rtag = vars(rb).pop("model_sha256", None)
        if rtag != sha256(zbytes):
            raise ValueError(f"{rp} belongs to another model than {mp} (its model_sha256 does not match)")
        rb.device = model.device
        model.replay_buffer = rb
        info["replay_buffer"] = str(rp)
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
