"""The tuned stable-baselines3 configurations (PPO, SAC, TD3) per task, and ``--set`` overrides.

One frozen dataclass per algorithm holds its SB3 hyper-parameters (SB3's names) and the run
settings ``train.py`` uses (parallel envs, budget, evaluation and checkpoint frequencies, env
kwargs); :data:`CONFIGS` ``[algo][env_id]`` holds the tuned values with the reasons in
comments (benchmark: ``tests/benchmarks/test_rl_bench.py``). A task without its own entry
trains with the setting of its flier's first task (:func:`config_for`).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass, field, fields, replace

import flapenv.registry as registry
from flapenv import checks

__all__ = ["ALGOS", "PPOConfig", "SACConfig", "TD3Config", "CONFIGS", "config_for", "with_overrides", "config_dict",
           "MAX_WIDTH"]

#: the algorithms ``train.py`` trains (saved models of A2C and DDPG are also recognised)
ALGOS = ("ppo", "sac", "td3")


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

    def ppo_kwargs(self):
        """Deprecated name of :meth:`sb3_kwargs`."""
        warnings.warn("PPOConfig.ppo_kwargs is deprecated; use sb3_kwargs", DeprecationWarning, stacklevel=2)
        return self.sb3_kwargs()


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


def _id(alias):
    return registry.task(alias).id


_BIRD_PPO = PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000)

#: the tuned configurations, ``CONFIGS[algo][env_id]`` (benchmark: tests/benchmarks/test_rl_bench.py)
CONFIGS = {
    "ppo": {
        _id("hawkmoth"): PPOConfig(),
        _id("bird"): _BIRD_PPO,
        # tasks beyond regulation: each its flier's regulation setting (episodes, scales and
        # action ranges are the same; measured success in the README's task table)
        _id("hawkmoth_altitude"): PPOConfig(),
        # four gusts per episode: at the hover's 300k steps 22 % success (cost 298); 1M steps
        # (1.4 min on 2 cores): 100 %, cost 12.6 (seed 0, 100 seeded episodes)
        _id("hawkmoth_gusts"): PPOConfig(total_timesteps=1_000_000),
        _id("bird_climb"): _BIRD_PPO,
        _id("bird_gusts"): _BIRD_PPO,
    },
    "sac": {
        _id("hawkmoth"): SACConfig(),
        # bird: 100 % success from ≈ 10k steps on, cost ≈ 0.4-0.7 from 20k (episodes of 80 decisions)
        _id("bird"): SACConfig(total_timesteps=40_000, checkpoint_freq=20_000),
    },
    "td3": {
        _id("hawkmoth"): TD3Config(),
        # bird: 100 % success from ≈ 5k steps on, cost ≈ 0.55 from 25k
        _id("bird"): TD3Config(total_timesteps=40_000, checkpoint_freq=20_000),
    },
}


_DEFAULTS = {"ppo": PPOConfig, "sac": SACConfig, "td3": TD3Config}


def config_for(algo, env, *, untuned=False):
    """The tuned configuration of ``algo`` on the task ``env`` (alias or id): its own entry of
    :data:`CONFIGS`, else that of the first task of the same flier that has one (a new task
    trains with its flier's tuned setting). When neither exists: with ``untuned`` the
    algorithm's dataclass defaults, else a ValueError that says what is missing and how to train
    anyway (``train.py --set``)."""
    checks.choice("algo", algo, CONFIGS)
    spec = registry.task(env)
    table = CONFIGS[algo]
    if spec.id in table:
        return table[spec.id]
    for other in registry.TASKS.values():
        if other.flier == spec.flier and other.id in table:
            return table[other.id]
    if untuned:
        return _DEFAULTS[algo]()
    tuned = sorted({registry.alias_of(i) for i in table if i in registry.ENV_IDS})
    raise ValueError(f"no tuned {algo} configuration for {spec.alias}: neither it nor another {spec.flier} task has "
                     f"one (tuned for {', '.join(tuned) or 'no task'}); to train it on the untuned defaults of "
                     f"{_DEFAULTS[algo].__name__}, give the settings that matter with --set, e.g. "
                     f"--set total_timesteps=50000 --set learning_rate=1e-3")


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
        if not (checks.is_integer(value) or (isinstance(value, float) and value.is_integer())):
            raise TypeError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if kind is float:
        if not checks.is_number(value):
            raise TypeError(f"{name} must be a number, got {value!r}")
        return float(value)
    if kind is tuple:
        if not isinstance(value, (list, tuple)) or not all(checks.is_integer(v) for v in value):
            raise TypeError(f"{name} must be a list of integers (layer widths), got {value!r}")
        bad = [int(v) for v in value if not 1 <= v <= MAX_WIDTH]
        if bad:  # a zero-width layer makes the actions ignore the observation; torch refuses negatives
            raise ValueError(f"{name}: layer widths must be integers in [1, {MAX_WIDTH}], got {bad[0]} "
                             f"(an empty list: no hidden layer)")
        return tuple(int(v) for v in value)
    if kind is dict and not isinstance(value, dict):
        raise TypeError(f"{name} must be a dict, got {value!r}")
    return value


_COUNTS = ("n_envs", "n_steps", "n_epochs", "total_timesteps", "train_freq", "gradient_steps", "policy_delay",
           "buffer_size")
#: widest hidden layer ``net_arch`` accepts (the tuned ones are 64 and 256 wide)
MAX_WIDTH = 4096
#: accepted ranges of the numeric settings, as flapenv.checks.number bounds (default: >= 0).
#: Beyond the training-specific ones the bounds are where training cannot work: a learning rate
#: above 0.1 makes Adam diverge on these networks within one update; ``log_std_init`` outside
#: [-10, 2] is a Gaussian of std below 5e-5 (no exploration) or above 7.4 (actions in [-1, 1]
#: land on the clip bounds); noise stds beyond 1 (SAC/TD3) likewise.
_RANGES = {**{k: dict(lo=1) for k in _COUNTS}, "batch_size": dict(lo=2),  # (SB3 normalises advantages in a batch)
           "gamma": dict(lo=0, hi=1, lo_open=True), "tau": dict(lo=0, hi=1, lo_open=True),
           "gae_lambda": dict(lo=0, hi=1), "learning_rate": dict(lo=0, hi=0.1, lo_open=True),
           "clip_range": dict(lo=0, hi=1, lo_open=True), "max_grad_norm": dict(lo=0, lo_open=True),
           "log_std_init": dict(lo=-10, hi=2), "ent_coef": dict(lo=0, hi=1), "action_noise_std": dict(lo=0, hi=1),
           "target_policy_noise": dict(lo=0, hi=1), "target_noise_clip": dict(lo=0, hi=1)}


def _range_text(lo=None, hi=None, lo_open=False):
    if hi is not None and lo is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    return "finite"


def with_overrides(cfg, overrides):
    """``cfg`` with some fields replaced: ``overrides`` maps field names to values (strings as
    typed on the command line, ``"64,64"`` for ``net_arch``, JSON for ``env_kwargs``, or
    already-typed values). The dataclass validates nothing else, so the ranges SB3 needs are
    checked here. Raises ValueError/TypeError naming the field and what it accepts."""
    names = {f.name for f in fields(cfg)}
    out = {}
    for key, value in dict(overrides or {}).items():
        if key not in names:
            raise ValueError(f"{key!r} is not a {cfg.algo} setting; one of {sorted(names)}")
        try:
            v = _coerce(key, value, getattr(cfg, key))
        except ValueError as exc:
            if str(exc).startswith(f"{key}:"):  # read, and out of range
                raise
            raise ValueError(f"{key}: cannot read {value!r} ({exc})") from None
        if checks.is_number(v):
            bounds = _RANGES.get(key, dict(lo=0))
            try:
                checks.number(key, v, **bounds)
            except ValueError:
                raise ValueError(f"{key} must be {_range_text(**bounds)}, got {v}") from None
        out[key] = v
    return replace(cfg, **out)


def config_dict(cfg):
    """A JSON-ready dict of a configuration (with its ``algo``)."""
    d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}
    return {"algo": cfg.algo, **d}
