"""Sweeps on Ray Tune: envs × methods × seeds × scenarios, trained and evaluated as Tune trials,
aggregated over seeds with interquartile means and stratified-bootstrap confidence intervals.

One trial is one (env, method, seed). A *method* is an RL algorithm of ``train.py`` (``ppo``,
``sac``, ``td3``: trained by :func:`controllers.agents.training.main` in the Ray worker,
in-process, then evaluated) or a classical controller of :mod:`controllers.registry`
(``open_loop``, ``averaged_lqr``, ``floquet_lqr``, ``averaged_lqi``, ``floquet_lqi``, ``mpc``:
designed, then evaluated). Every trial is evaluated on every scenario of the sweep
(``nominal``, ``gust``, ``randomized``, …: :data:`controllers.benchmark.evaluate.SCENARIOS`) on
the same seeded episodes for a given seed ``s`` (``episode_seed + 10000·s``,
:func:`controllers.cli.episode_seed`), so methods are compared on paired episodes; the seed
of a classical controller only picks those episodes (its design is deterministic).

Examples::

    python -m controllers.sweep --env hawkmoth --method ppo --seeds 0-4             # 5 PPO seeds
    python -m controllers.sweep --env hawkmoth bird --method ppo sac averaged_lqr mpc \\
        --seeds 0-4 --scenarios nominal gust randomized --out sweeps/benchmark
    python -m controllers.sweep --config sweep.toml                  # the same keys in a file
    python -m controllers.sweep --resume sweeps/benchmark            # continue an interrupted sweep
    python -m controllers.sweep --aggregate sweeps/benchmark         # re-aggregate (no Ray needed)
    python -m controllers.sweep --search --env hawkmoth --method ppo --num-samples 20 --timesteps 300000
    python -m controllers.sweep --address auto ...                   # on a running Ray cluster

A config file (TOML or JSON) holds the same keys as the options, e.g.::

    env = ["hawkmoth", "bird"]
    method = ["ppo", "averaged_lqr"]
    seeds = [0, 1, 2, 3, 4]
    scenarios = ["nominal", "gust"]
    timesteps = 300000
    [set.ppo]                    # train.py --set overrides per algorithm
    learning_rate = 1e-3

Where things go (``--out``, default ``sweeps/<name>``)::

    sweep.json                     the sweep's settings (read back by --resume)
    tune/                          Ray Tune's experiment: state, per-trial results, checkpoints
    runs/<env>__<algo>__s<seed>__<stamp>/   each RL trial's run directory, train.py's layout
                                   (python -m controllers.evaluate --agent 'runs/hawkmoth__ppo__s*' pools them)
    attempts.jsonl                 one line per trial start (retries and resumes show up here)
    trials.json                    the final metrics and learning curve of every trial
    aggregate.json, aggregate.md   IQM and 95 % stratified-bootstrap interval per env × method × scenario
    final.png, curves.png          final success and cost with intervals; learning curves (IQM, interval band)
    best_config.json               --search: the best configuration (as train.py --set arguments)

Ray: by default a local instance on this machine (``ray.init`` with its CPUs, no dashboard);
``--address`` connects to an existing cluster (``auto``, ``ray://host:10001`` or ``host:6379``),
started with Ray's own tools — ``ray start --head`` on one machine and ``ray start
--address=<head>:6379`` on the others, ``ray up cluster.yaml`` on a cloud, KubeRay on
Kubernetes. On a cluster of several machines ``--out`` must be on storage every node sees (NFS,
or a cloud bucket mounted at the same path): the run directories and Tune's checkpoints are
written there. Each trial holds ``--cpus-per-trial`` CPUs (default 1: the envs are compiled
kernels stepped in one process, the networks small), so a 2-core machine runs two trials at
once.

Faults: a trial that raises is retried up to ``--max-failures`` times (Tune's
``FailureConfig``), continuing from its last Tune checkpoint (taken at every periodic
evaluation); an interrupted sweep (Ctrl-C, a killed driver) resumes with ``--resume DIR``
(``Tuner.restore``): finished trials are not run again, unfinished ones continue from their last
checkpoint.

Aggregation: per env × method × scenario, the interquartile mean (IQM: the mean of the middle
50 % of the seeds' scores, trimmed 25 % each side) with a 95 % percentile interval from the
stratified bootstrap (runs resampled with replacement within each task), the estimator of
Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021) and its
``rliable`` package; and per env × method over all scenarios of the sweep, each scenario a
stratum. Computed here with numpy/scipy: ``rliable`` 1.2 does not import with pandas 3
(its pinned ``arch`` < 8 fails at import) and with ``arch`` ≥ 8 its bootstrap call is rejected.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import flapenv.registry as registry
from flapenv import checks, jsonio

from flapenv.envs.control import ControlModel

from controllers import cli
from controllers import registry as controllers_registry
from controllers.agents import training
from controllers.agents.configs import ALGOS, config_for, with_overrides
from controllers.agents.policy import SB3Policy
from controllers.agents.storage import vecnormalize_path
from controllers.benchmark.episodes import evaluate_controller
from controllers.benchmark.evaluate import SCENARIOS

__all__ = ["SweepSpec", "RL_METHODS", "CLASSICAL_METHODS", "SEARCH_SPACES", "run_sweep", "run_trial",
           "iqm", "stratified_bootstrap_ci", "aggregate", "main"]

RL_METHODS = ALGOS  # trained by train.py
CLASSICAL_METHODS = controllers_registry.names("classical")  # designed (controllers.registry)
#: the per-scenario metrics reported to Tune and aggregated (controllers.evaluate.evaluate_controller)
METRICS = ("success_rate", "mean_cost", "mean_time_in_envelope_s", "mean_effort", "violation_rate")
#: the seeded episodes of seed s: eval_seed + EPISODE_SEED_STRIDE · s (paired across methods)
EPISODE_SEED_STRIDE = cli.EPISODE_SEED_STRIDE
#: search objective: the success rate, ties broken by the mean cost (100 units of cost weigh
#: as much as 10 % success; the tuned PPO's cost is ≈ 2, an untrained policy's ≈ 30-300)
COST_WEIGHT = 1e-3


def _objective(success_rate, mean_cost):
    if mean_cost is None or not math.isfinite(mean_cost):
        return float(success_rate) - 1.0
    return float(success_rate) - COST_WEIGHT * float(mean_cost)


# ---------------------------------------------------------------------------------------------
# the sweep's settings
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs (validated; the grid is envs × methods × seeds).

    Attributes
    ----------
    envs : task aliases (:data:`flapenv.registry.TASKS`) or their ids (stored as ids).
    methods : RL algorithms and/or classical controllers (see the module doc).
    seeds : training seeds (RL) and episode-set seeds (all methods), each in [0, 2**31 - 1].
    scenarios : evaluation scenarios, keys of :data:`controllers.evaluate.SCENARIOS`.
    timesteps : RL training steps (None: each algorithm's tuned budget).
    eval_episodes : episodes per scenario in a trial's final evaluation (``--episodes``).
    eval_seed : seed of the first evaluation episode of seed 0 (``--episode-seed``).
    eval_freq : RL: periodic evaluation, Tune report and checkpoint every this many steps
        (None: the tuned configuration's).
    periodic_episodes : episodes of each periodic evaluation (the learning curves).
    overrides : ``{algo: {setting: value}}``, ``train.py --set`` per algorithm.
    """

    envs: tuple = ("hawkmoth",)
    methods: tuple = ("ppo",)
    seeds: tuple = (0, 1, 2, 3, 4)
    scenarios: tuple = ("nominal",)
    timesteps: int | None = None
    eval_episodes: int = 100
    eval_seed: int = 20_000
    eval_freq: int | None = None
    periodic_episodes: int = 50
    overrides: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("envs", "methods", "seeds", "scenarios"):
            v = getattr(self, name)
            if isinstance(v, (str, int)) or not hasattr(v, "__iter__"):
                raise TypeError(f"{name} must be a list, got {v!r}")
            v = tuple(v)
            if not v:
                raise ValueError(f"{name} must not be empty")
            if len(set(v)) != len(v):
                raise ValueError(f"{name} has duplicates: {list(v)}")
            object.__setattr__(self, name, v)
        envs = []
        for e in self.envs:
            try:
                envs.append(registry.task(e).id)
            except (ValueError, TypeError):
                raise ValueError(f"envs: unknown env {e!r}; one of {list(registry.TASKS)} or their ids") from None
        object.__setattr__(self, "envs", tuple(envs))
        bad = [m for m in self.methods if m not in RL_METHODS + CLASSICAL_METHODS]
        if bad:
            raise ValueError(f"methods: unknown {bad}; one of {list(RL_METHODS + CLASSICAL_METHODS)}")
        for s in self.seeds:
            if not checks.is_integer(s) or not 0 <= s <= cli.SEED_MAX:
                raise ValueError(f"seeds must be integers in [0, 2**31 - 1], got {s!r}")
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        bad = [s for s in self.scenarios if s not in SCENARIOS]
        if bad:
            raise ValueError(f"scenarios: unknown {bad}; one of {list(SCENARIOS)}")
        for e in self.envs:
            if not any(_alias(e) in SCENARIOS[sc] for sc in self.scenarios):
                raise ValueError(f"scenarios: none of {list(self.scenarios)} is defined for {_alias(e)}")
        for name, lo in (("timesteps", 1), ("eval_freq", 1), ("eval_episodes", 1), ("periodic_episodes", 1),
                         ("eval_seed", 0)):
            v = getattr(self, name)
            if v is None and name in ("timesteps", "eval_freq"):
                continue
            if not checks.is_integer(v) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not isinstance(self.overrides, dict):
            raise TypeError(f"overrides must be a dict {{algo: {{setting: value}}}}, got {self.overrides!r}")
        self._check_overrides()
        for m in self.methods:
            if m in CLASSICAL_METHODS:
                bad = [_alias(e) for e in self.envs if not controllers_registry.controller(m).supports(e)]
                if bad:
                    raise ValueError(f"methods: {m} does not support {', '.join(bad)}")

    def _check_overrides(self):
        for algo, sets in self.overrides.items():
            if algo not in RL_METHODS:
                raise ValueError(f"overrides: {algo!r} is not an RL method; one of {list(RL_METHODS)}")
            if not isinstance(sets, dict):
                raise TypeError(f"overrides[{algo!r}] must be a dict of settings, got {sets!r}")
            for env_id in self.envs:
                try:
                    cfg = config_for(algo, env_id)
                except ValueError:
                    continue  # (refused when its trial would run)
                with_overrides(cfg, sets)  # raises naming the setting

    def trials(self):
        """The grid, one dict per trial (the order Tune's grid search runs them in)."""
        return [dict(env=e, method=m, seed=s) for s in self.seeds for m in self.methods for e in self.envs]

    def to_json(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def parse_seeds(items):
    """``["0-4"]`` / ``["0", "3,7"]`` / ``["0-2", "10"]`` -> a tuple of seeds
    (:func:`controllers.cli.parse_seeds`)."""
    return cli.parse_seeds(items)


# ---------------------------------------------------------------------------------------------
# the trial (runs in a Ray worker)
# ---------------------------------------------------------------------------------------------
def _alias(env_id):
    try:
        return registry.task(env_id).alias
    except ValueError:  # (rows of a sweep over ids no longer registered)
        return str(env_id).split("/")[-1]


def trial_key(config):
    return f"{_alias(config['env'])}__{config['method']}__s{config['seed']}"


def _scenario_kwargs(scenario, env_id):
    return SCENARIOS[scenario][_alias(env_id)]


def _evaluate_scenarios(policy, config):
    env_id, out = config["env"], {}
    seed = cli.episode_seed(config["eval_seed"], config["seed"])
    for sc in config["scenarios"]:
        if _alias(env_id) not in SCENARIOS[sc]:  # e.g. "gust" on a task with its own gust schedule
            out.update({f"{sc}/{k}": None for k in METRICS})
            continue
        r = evaluate_controller(policy, env_id, config["eval_episodes"], seed=seed,
                                env_kwargs=_scenario_kwargs(sc, env_id))
        out.update({f"{sc}/{k}": r[k] for k in METRICS})
        lo, hi = r["success_rate_ci95"]
        out[f"{sc}/success_rate_ci95_lo"], out[f"{sc}/success_rate_ci95_hi"] = lo, hi
    return out


def _first_run(config, res):
    """The first scenario of the sweep that ran on this env (its metrics are the trial's headline)."""
    return next((sc for sc in config["scenarios"] if res[f"{sc}/success_rate"] is not None), config["scenarios"][0])


_DESIGNS = {}  # (env_id, method) -> policy: a reused Ray actor designs each controller once


def build_controller(method, env_id):
    """The policy of a classical controller on ``env_id`` (:func:`controllers.registry.build`,
    as the evaluator builds it); cached per process."""
    import gymnasium as gym

    if (env_id, method) not in _DESIGNS:
        env = gym.make(env_id)
        model = ControlModel.from_env(env.unwrapped)
        env.close()
        _DESIGNS[env_id, method] = controllers_registry.build(method, model)
    return _DESIGNS[env_id, method]


def _log_attempt(config, **extra):
    """One line per trial start in ``<out>/attempts.jsonl`` (retries and resumes are visible)."""
    line = json.dumps({"trial": trial_key(config), "time": time.time(), "pid": os.getpid(), **extra}) + "\n"
    with open(Path(config["out"]) / "attempts.jsonl", "a") as fh:  # O_APPEND: lines never interleave
        fh.write(line)


def run_trial(config):
    """The Tune trainable: one (env, method, seed) of a sweep, reporting to Tune as it goes."""
    if config["method"] in RL_METHODS:
        return _rl_trial(config)
    from ray import tune

    _log_attempt(config)
    t0 = time.perf_counter()
    policy = build_controller(config["method"], config["env"])
    res = _evaluate_scenarios(policy, config)
    first = _first_run(config, res)
    tune.report({"phase": "final", "timesteps": 0, "success_rate": res[f"{first}/success_rate"],
                 "mean_cost": res[f"{first}/mean_cost"],
                 "objective": _objective(res[f"{first}/success_rate"], res[f"{first}/mean_cost"]),
                 "trial_seconds": time.perf_counter() - t0, **res})


def _copy_into(src: Path, dst: Path):
    import shutil

    for p in src.rglob("*"):
        if p.is_file():
            q = dst / p.relative_to(src)
            q.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, q)


def _rl_trial(config):
    import shutil
    import tempfile

    from ray import tune

    algo, env_id, seed = config["method"], config["env"], config["seed"]
    name = f"{_alias(env_id)}__{algo}__s{seed}__{config['stamp']}"
    if config.get("search"):  # many configurations of one seed: one directory each
        name += f"__{tune.get_context().get_trial_id()}"
    run_dir = Path(config["out"]) / "runs" / name
    run_dir.mkdir(parents=True, exist_ok=True)
    argv = ["--algo", algo, "--env", env_id, "--seeds", str(seed), "--out", str(run_dir), "--no-progress",
            "--episodes", str(config["periodic_episodes"]), "--threads", "1"]
    for k, v in (config["overrides"].get(algo) or {}).items():
        argv += ["--set", f"{k}={json.dumps(v) if isinstance(v, (dict, list)) else v}"]
    if config["timesteps"]:
        argv += ["--timesteps", str(config["timesteps"])]
    if config["eval_freq"]:
        # a Tune checkpoint at every periodic evaluation: a retry loses at most one interval
        argv += ["--eval-freq", str(config["eval_freq"]), "--checkpoint-freq", str(config["eval_freq"])]
    else:
        cfg = with_overrides(config_for(algo, env_id), config["overrides"].get(algo) or {})
        argv += ["--checkpoint-freq", str(cfg.eval_freq)]

    trained = False
    ck = tune.get_checkpoint()
    if ck is not None:  # a retry or a resumed sweep: continue from the last checkpoint
        with ck.as_directory() as d:
            d = Path(d)
            meta = json.loads((d / "trial.json").read_text())
            _copy_into(d, run_dir)
        trained = meta["model"] == "model.zip"
        if not trained:
            argv += ["--resume", str(run_dir / meta["model"])]
        _log_attempt(config, resumed_from=meta["model"])
    else:
        if training.existing_run_files(run_dir):  # an attempt that failed before its first checkpoint
            argv += ["--overwrite"]
        _log_attempt(config)

    fault = config.get("fault") or {}
    last = {}  # the last periodic evaluation's metrics, carried into every report

    def report_checkpoint(metrics, model_path):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            rel = model_path.relative_to(run_dir)
            for f in (rel, vecnormalize_path(rel), Path("progress.json"), Path("summary.json")):
                if (run_dir / f).exists():
                    (tmp / f).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(run_dir / f, tmp / f)
            (tmp / "trial.json").write_text(json.dumps({"model": str(rel)}))
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(tmp)))

    def on_event(event, data):
        if event != "progress":
            return
        ev = data["evaluation"]
        if ev is not None:
            last.update(success_rate=ev["success_rate"], mean_cost=ev["mean_cost"],
                        mean_time_in_envelope_s=ev["mean_time_in_envelope_s"],
                        objective=_objective(ev["success_rate"], ev["mean_cost"]))
        if data["checkpoint"] is None or not last:
            return
        report_checkpoint({"phase": "train", "timesteps": data["timesteps"], **last}, data["checkpoint"])
        if fault.get("after_timesteps") and data["timesteps"] >= fault["after_timesteps"]:
            marker = run_dir / ".fault-injected"
            if not marker.exists():  # once: the retry goes through
                marker.write_text("")
                raise RuntimeError(f"injected fault in {trial_key(config)} at {data['timesteps']} steps")

    t0 = time.perf_counter()
    if not trained:
        rc = training.main(argv, on_event=on_event, handle_signals=False)
        if rc != 0:
            raise RuntimeError(f"train.py {' '.join(argv)} exited with {rc}")
        summary = json.loads((run_dir / "summary.json").read_text())
        fin = summary["final"]
        # the trained pair as a checkpoint: a retry from here only evaluates
        report_checkpoint({"phase": "trained", "timesteps": summary["timesteps"], "success_rate": fin["success_rate"],
                           "mean_cost": fin["mean_cost"], "mean_time_in_envelope_s": fin["mean_time_in_envelope_s"],
                           "objective": _objective(fin["success_rate"], fin["mean_cost"])}, run_dir / "model.zip")
    summary = json.loads((run_dir / "summary.json").read_text())
    res = _evaluate_scenarios(SB3Policy.from_run(run_dir), config)
    first = _first_run(config, res)
    tune.report({"phase": "final", "timesteps": summary["timesteps"], "success_rate": res[f"{first}/success_rate"],
                 "mean_cost": res[f"{first}/mean_cost"],
                 "mean_time_in_envelope_s": res[f"{first}/mean_time_in_envelope_s"],
                 "objective": _objective(res[f"{first}/success_rate"], res[f"{first}/mean_cost"]),
                 "train_seconds": summary.get("train_seconds"), "trial_seconds": time.perf_counter() - t0,
                 "run_dir": str(run_dir),
                 "curve": json.dumps([[h["timesteps"], h["success_rate"], h["mean_cost"]]
                                      for h in summary["history"] if h.get("tag") == "periodic"]), **res})


# ---------------------------------------------------------------------------------------------
# search spaces (--search): Optuna proposes, ASHA stops the weak early
# ---------------------------------------------------------------------------------------------
def _ppo_space(tune):
    return {"learning_rate": tune.loguniform(1e-4, 3e-3), "n_steps": tune.choice([64, 128, 256]),
            "batch_size": tune.choice([256, 512, 1024]), "n_epochs": tune.choice([5, 10, 20]),
            "gamma": tune.choice([0.95, 0.98, 0.99]), "gae_lambda": tune.uniform(0.9, 1.0),
            "clip_range": tune.uniform(0.1, 0.3), "log_std_init": tune.uniform(-2.5, -0.5)}


def _off_policy_space(tune):
    return {"learning_rate": tune.loguniform(1e-4, 3e-3), "batch_size": tune.choice([128, 256, 512]),
            "gamma": tune.choice([0.95, 0.98, 0.99]), "tau": tune.loguniform(1e-3, 2e-2),
            "gradient_steps": tune.choice([1, 2, 4])}


#: the hyper-parameters --search explores per algorithm (names of the train.py configurations)
SEARCH_SPACES = {"ppo": _ppo_space, "sac": _off_policy_space, "td3": _off_policy_space}


# ---------------------------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------------------------
class SweepResult(dict):
    """What :func:`run_sweep` returns (a dict with attribute access, like scipy's
    ``OptimizeResult``): ``success`` (every trial finished), ``message``, ``out``, ``trials``
    (the per-trial records), ``aggregate`` (the aggregated rows), ``errors`` (trial key ->
    error), ``interrupted``, ``wall_seconds``, ``best`` (--search: the best configuration)."""

    __getattr__ = dict.get

    def __repr__(self):
        return f"SweepResult(success={self.success}, message={self.message!r}, trials={len(self.trials or [])})"


def _progress_callback(total):
    from ray.tune import Callback

    class Progress(Callback):
        """One line per finished or failed trial (Tune's own tables are off: verbose=0). Counts
        from the trials' states, so that a restored sweep counts the trials it finished before."""

        def setup(self, **info):
            self.t0 = time.perf_counter()

        def on_trial_complete(self, iteration, trials, trial, **info):
            done = sum(t.status == "TERMINATED" for t in trials if t is not trial) + 1
            r = trial.last_result or {}
            sc = next((k.split("/")[0] for k in r if k.endswith("/success_rate")), None)
            what = f"success {r[sc + '/success_rate']:.0%}" if sc else "no result"
            if not sc and r.get("objective") is not None:
                what = f"stopped early at {r.get('timesteps', 0):,} steps (objective {r['objective']:.3f})"
            print(f"[{done}/{total} trials, {time.perf_counter() - getattr(self, 't0', time.perf_counter()):.0f} s] "
                  f"{_trial_name(trial) if trial.config.get('search') else trial_key(trial.config)}: {what}"
                  + (f" ({sc})" if sc else ""), flush=True)

        def on_trial_error(self, iteration, trials, trial, **info):
            print(f"[trial failed] {trial_key(trial.config)}: {trial.error_file or ''}", flush=True)

        def on_trial_recover(self, iteration, trials, trial, **info):
            print(f"[trial failed, retrying from its last checkpoint] {trial_key(trial.config)}", flush=True)

    return Progress()


def _ray_init(address=None, num_cpus=None, verbose=False):
    import ray

    if ray.is_initialized():
        return
    # the workers' own output (train.py's lines) only with --verbose: one line per finished trial
    # says enough, and a failing trial's traceback is in its error file (printed when it fails)
    kw = dict(include_dashboard=False, configure_logging=True, logging_level="WARNING", log_to_driver=verbose)
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(num_cpus=num_cpus or os.cpu_count(), **kw)


def run_sweep(spec: SweepSpec | None = None, out=None, *, resume=False, address=None, num_cpus=None,
              cpus_per_trial=1.0, max_failures=2, max_concurrent=None, search=False, num_samples=8,
              search_seed=0, fault=None, verbose=False, reps=10_000, progress=True):
    """Run (or, ``resume=True``, continue) the sweep ``spec`` with its files in ``out``; then
    aggregate. Returns a :class:`SweepResult`; a sweep with failed or unfinished trials returns
    ``success=False`` and says which (it does not raise), and aggregates what finished."""
    from ray import tune

    out = Path(out).resolve()
    spec_file = out / "sweep.json"
    if resume:
        if not spec_file.is_file():
            raise FileNotFoundError(f"--resume {out}: no sweep.json there (not a sweep directory)")
        saved = json.loads(spec_file.read_text())
        spec = SweepSpec(**{k: v for k, v in saved["spec"].items()})
        stamp, search, num_samples = saved["stamp"], saved.get("search", False), saved.get("num_samples", num_samples)
        fault = None  # a fault injected once is not injected again
    else:
        if spec is None:
            raise ValueError("spec is required for a new sweep")
        if (out / "tune").exists() or spec_file.exists():
            raise FileExistsError(f"{out} already holds a sweep: continue it with --resume {out}, or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        jsonio.write_json(spec_file, {"spec": spec.to_json(), "stamp": stamp, "search": search,
                                      "num_samples": num_samples})
    if search and (len(spec.methods) != 1 or spec.methods[0] not in RL_METHODS or len(spec.envs) != 1):
        raise ValueError("--search tunes one RL algorithm on one env: give one --method (ppo, sac, td3) and one --env")
    const = dict(out=str(out), stamp=stamp, scenarios=list(spec.scenarios), timesteps=spec.timesteps,
                 eval_episodes=spec.eval_episodes, eval_seed=spec.eval_seed, eval_freq=spec.eval_freq,
                 periodic_episodes=spec.periodic_episodes, overrides=spec.overrides, fault=fault)
    _ray_init(address, num_cpus, verbose)
    trainable = tune.with_resources(run_trial, {"cpu": float(cpus_per_trial)})
    path = out / "tune"
    t0 = time.perf_counter()
    if search:
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch

        algo, env_id = spec.methods[0], spec.envs[0]
        cfg = config_for(algo, env_id)
        budget = spec.timesteps or cfg.total_timesteps
        freq = spec.eval_freq or cfg.eval_freq
        space = SEARCH_SPACES[algo](tune)
        const.update(timesteps=budget, eval_freq=freq)
        param_space = dict(const, env=env_id, method=algo, seed=spec.seeds[0], search=True,
                           overrides={**spec.overrides, algo: {**spec.overrides.get(algo, {}), **space}})
        # Optuna sees the nested "overrides/<algo>/<key>" leaves; ASHA compares at each report
        tune_config = tune.TuneConfig(
            metric="objective", mode="max", num_samples=num_samples,
            search_alg=OptunaSearch(seed=search_seed), max_concurrent_trials=max_concurrent,
            # ASHA ends any trial that reaches max_t, and SB3 overshoots the budget by up to a
            # rollout: max_t well past it, so that ASHA stops trials only at its rungs and the
            # survivors reach their final evaluation
            scheduler=ASHAScheduler(time_attr="timesteps", max_t=10 * budget, grace_period=freq, reduction_factor=3),
            reuse_actors=False, trial_name_creator=_trial_name, trial_dirname_creator=_trial_name)
        total = num_samples
    else:
        param_space = dict(const, env=tune.grid_search(list(spec.envs)), method=tune.grid_search(list(spec.methods)),
                           seed=tune.grid_search(list(spec.seeds)))
        tune_config = tune.TuneConfig(max_concurrent_trials=max_concurrent, reuse_actors=True,
                                      trial_name_creator=_trial_name, trial_dirname_creator=_trial_name)
        total = len(spec.trials())
    run_config = tune.RunConfig(
        name="tune", storage_path=str(out), verbose=1 if verbose else 0,
        failure_config=tune.FailureConfig(max_failures=max_failures),
        # every checkpoint kept (a model pair is ~0.2 MB): num_to_keep would force an experiment
        # snapshot per checkpoint
        checkpoint_config=tune.CheckpointConfig(),
        callbacks=[_progress_callback(total)] if progress else [])
    if resume and tune.Tuner.can_restore(str(path)):
        tuner = tune.Tuner.restore(str(path), trainable, resume_unfinished=True, resume_errored=True,
                                   param_space=param_space)
    else:
        tuner = tune.Tuner(trainable, param_space=param_space, tune_config=tune_config, run_config=run_config)
    import ray

    print(f"sweep: {total} trials on Ray ({ray.cluster_resources().get('CPU', 0):g} CPUs, {cpus_per_trial:g} per trial); "
          f"files in {out}", flush=True)
    grid = tuner.fit()
    wall = time.perf_counter() - t0
    # interrupted (Ctrl-C, a lost driver) = some trial not yet created, pending, paused or running
    statuses = [t.status for t in tune.ExperimentAnalysis(str(path)).trials]
    ended = len(statuses) == total and all(st in ("TERMINATED", "ERROR") for st in statuses)
    return _finish(out, spec, grid, wall, search=search, reps=reps, ended=ended)


def _trial_name(trial):
    return f"{trial_key(trial.config)}_{trial.trial_id}"


def _curve(metrics, df):
    """The learning curve of one trial, ``[[timesteps, success, cost], ...]``: from the run's own
    evaluation history (the final report carries it; it survives retries and resumes, which
    Tune's per-attempt result log does not), else from the Tune reports of a stopped trial."""
    if metrics.get("curve"):
        return json.loads(metrics["curve"])
    if df is None or "phase" not in df or "timesteps" not in df:
        return []
    d = df[df["phase"] == "train"]
    return [[int(t), float(s), float(c)] for t, s, c in zip(d["timesteps"], d["success_rate"], d["mean_cost"])]


def _finish(out, spec, grid, wall, *, search=False, reps=10_000, ended=True):
    records, errors, unfinished = [], {}, []
    for r in grid:
        cfg = r.config or {}
        key = trial_key(cfg) if cfg.get("method") else "?"
        m = r.metrics or {}
        if r.error is not None:
            errors[key] = f"{type(r.error).__name__}: {r.error}"
            continue
        if m.get("phase") != "final" and not (search and ended and m.get("objective") is not None):
            unfinished.append(key)
            continue
        rec = {"env": cfg["env"], "method": cfg["method"], "seed": cfg["seed"], "trial": key,
               "timesteps": m.get("timesteps"), "train_seconds": m.get("train_seconds"),
               "trial_seconds": m.get("trial_seconds"), "run_dir": m.get("run_dir"), "objective": m.get("objective"),
               "scenarios": {sc: {k: m.get(f"{sc}/{k}") for k in METRICS} for sc in spec.scenarios},
               "curve": _curve(m, r.metrics_dataframe)}
        if search:  # ASHA stops the weak ones early: they have no final evaluation
            rec["config"] = dict(cfg["overrides"].get(cfg["method"], {}))
            rec["stopped_early"] = m.get("phase") != "final"
            if rec["stopped_early"]:
                rec["scenarios"] = {sc: {k: None for k in METRICS} for sc in spec.scenarios}
        records.append(rec)
    agg = aggregate([r for r in records if not r.get("stopped_early")], spec.scenarios, reps=reps)
    jsonio.write_json(out / "trials.json", {"spec": spec.to_json(), "wall_seconds": wall, "trials": records,
                                            "errors": errors, "unfinished": unfinished})
    write_outputs(out, agg, records)
    best = None
    if search and records:
        full = [r for r in records if not r["stopped_early"]] or records  # compared at the full budget
        top = max(full, key=lambda r: r["objective"] if r["objective"] is not None else -math.inf)
        best = {"env": top["env"], "method": top["method"], "objective": top["objective"], "config": top["config"],
                "train_py": " ".join(f"--set {k}={v}" for k, v in top["config"].items())}
        jsonio.write_json(out / "best_config.json", best)
    expected = len(spec.trials()) if not search else len(records) + len(errors) + len(unfinished)
    ok = not errors and not unfinished and len(records) == expected and ended
    msg = (f"{len(records)} of {expected} trials finished in {wall:.0f} s" +
           (f"; failed: {sorted(errors)}" if errors else "") +
           (f"; unfinished: {sorted(unfinished)}" if unfinished else "") +
           (f"; interrupted: continue with --resume {out}" if not ended else ""))
    return SweepResult(success=ok, message=msg, out=out, trials=records, aggregate=agg, errors=errors,
                       interrupted=not ended, wall_seconds=wall, best=best)


# ---------------------------------------------------------------------------------------------
# aggregation: IQM and stratified bootstrap (Agarwal et al. 2021), in numpy/scipy
# ---------------------------------------------------------------------------------------------
def iqm(scores, axis=None):
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean`` cutting 25 %
    each side; rliable's ``aggregate_iqm``), over all runs and tasks by default."""
    from scipy.stats import trim_mean

    a = np.asarray(scores, float)
    if axis is None:
        a, axis = a.reshape(-1), 0
    return trim_mean(a, 0.25, axis=axis)


def stratified_bootstrap_ci(scores, func=iqm, *, reps=10_000, confidence=0.95, seed=0):
    """Percentile interval of ``func`` (of a ``(runs, tasks)`` score matrix) under the
    stratified bootstrap: each replicate resamples the runs with replacement *within every
    task* (a column), so each task keeps its number of runs. Returns ``(lo, hi)``; one run
    gives the degenerate interval ``(x, x)``."""
    s = np.asarray(scores, float)
    if s.ndim == 1:
        s = s[:, None]
    if s.ndim != 2 or s.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, tasks) matrix, got shape {np.shape(scores)}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    rng = np.random.default_rng(seed)
    n, t = s.shape
    idx = rng.integers(0, n, size=(reps, n, t))
    samples = s[idx, np.arange(t)]  # (reps, runs, tasks)
    est = np.array([func(x) for x in samples]) if func is not iqm else iqm(samples.reshape(reps, -1), axis=1)
    a = (1 - confidence) / 2
    lo, hi = np.quantile(est, [a, 1 - a])
    return float(lo), float(hi)


def aggregate(records, scenarios, metrics=METRICS, *, reps=10_000, seed=0):
    """Rows per env × method × scenario (and ``scenario="all"``: every scenario a stratum):
    ``seeds``, and per metric ``{"iqm", "ci95", "mean", "per_seed"}``."""
    groups = {}
    for r in records:
        groups.setdefault((r["env"], r["method"]), []).append(r)
    rows = []
    for (env, method), recs in groups.items():
        recs = sorted(recs, key=lambda r: r["seed"])
        for sc in list(scenarios) + (["all"] if len(scenarios) > 1 else []):
            row = {"env": env, "method": method, "scenario": sc, "seeds": [r["seed"] for r in recs]}
            for m in metrics:
                cols = list(scenarios) if sc == "all" else [sc]
                mat = np.array([[np.nan if r["scenarios"][c][m] is None else r["scenarios"][c][m] for c in cols]
                                for r in recs], float)
                if np.isnan(mat).any():
                    row[m] = None
                    continue
                lo, hi = stratified_bootstrap_ci(mat, reps=reps, seed=seed)
                row[m] = {"iqm": float(iqm(mat)), "ci95": [lo, hi], "mean": float(mat.mean()),
                          "per_seed": mat.mean(axis=1).tolist()}
            rows.append(row)
    return rows


def _fmt(v, pct=False):
    if v is None:
        return "—"
    f = (lambda x: f"{100 * x:.0f} %") if pct else (lambda x: f"{x:.3g}")
    lo, hi = v["ci95"]
    return f"{f(v['iqm'])} [{f(lo)}, {f(hi)}]"


def markdown_table(rows):
    """The aggregated rows as a Markdown table (IQM [95 % stratified-bootstrap CI])."""
    lines = ["| env | method | scenario | seeds | success, IQM [95 % CI] | cost, IQM [95 % CI] | "
             "time in envelope [s] | violation rate |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {_alias(r['env'])} | {r['method']} | {r['scenario']} | {len(r['seeds'])} | "
                     f"{_fmt(r['success_rate'], True)} | {_fmt(r['mean_cost'])} | "
                     f"{_fmt(r['mean_time_in_envelope_s'])} | {_fmt(r['violation_rate'])} |")
    return "\n".join(lines) + "\n"


def write_outputs(out, rows, records):
    """``aggregate.json``, ``aggregate.md``, ``final.png`` and ``curves.png`` in ``out``."""
    out = Path(out)
    jsonio.write_json(out / "aggregate.json", {"rows": rows})
    jsonio.write_atomic(out / "aggregate.md", markdown_table(rows))
    if rows:
        _plots(out, rows, records)


def _plots(out, rows, records):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({r["env"] for r in rows})
    # final success and cost per scenario, IQM with its interval, one group of bars per scenario
    fig, axes = plt.subplots(2, len(envs), figsize=(5.5 * len(envs), 6.5), squeeze=False)
    for j, env in enumerate(envs):
        rs = [r for r in rows if r["env"] == env]
        methods = list(dict.fromkeys(r["method"] for r in rs))
        scen = list(dict.fromkeys(r["scenario"] for r in rs))
        w = 0.8 / max(len(methods), 1)
        for i, m in enumerate(methods):
            for k, (metric, ax) in enumerate((("success_rate", axes[0, j]), ("mean_cost", axes[1, j]))):
                vals = [next((r[metric] for r in rs if r["method"] == m and r["scenario"] == s), None) for s in scen]
                x = np.arange(len(scen)) + (i - (len(methods) - 1) / 2) * w
                y = np.array([v["iqm"] if v else np.nan for v in vals])
                err = np.array([[v["iqm"] - v["ci95"][0], v["ci95"][1] - v["iqm"]] if v else [np.nan, np.nan]
                                for v in vals]).T
                ax.bar(x, y, w, yerr=err, capsize=3, label=m if k == 0 else None)
        for k, ax in enumerate(axes[:, j]):
            ax.set_xticks(np.arange(len(scen)), scen)
            ax.set_ylabel(["success (IQM, 95 % CI)", "cost (IQM, 95 % CI)"][k])
        axes[1, j].set_yscale("log")
        axes[0, j].set_ylim(0, 1.05)
        axes[0, j].set_title(_alias(env))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(out / "final.png", dpi=110)
    plt.close(fig)
    # learning curves: IQM over seeds at each evaluation step, bootstrap band
    curves = {}
    for r in records:
        if r["curve"]:
            curves.setdefault((r["env"], r["method"]), []).append(r["curve"])
    if not curves:
        return
    fig, axes = plt.subplots(2, len(envs), figsize=(5.5 * len(envs), 6.0), squeeze=False, sharex="col")
    for (env, method), cs in sorted(curves.items()):
        steps = sorted(set.intersection(*[{c[0] for c in cur} for cur in cs]))
        if not steps:
            continue
        for k, ax in enumerate(axes[:, envs.index(env)]):  # k = 0 success, 1 cost
            mat = np.array([[next(c[1 + k] for c in cur if c[0] == t) for t in steps] for cur in cs])  # (seeds, steps)
            band = np.array([stratified_bootstrap_ci(mat[:, [i]], reps=2000) for i in range(len(steps))])
            line, = ax.plot(np.array(steps) / 1e3, iqm(mat, axis=0), "o-", label=f"{method} ({len(cs)} seeds)")
            ax.fill_between(np.array(steps) / 1e3, band[:, 0], band[:, 1], alpha=0.25, color=line.get_color())
    for j, env in enumerate(envs):
        axes[0, j].set(title=f"{_alias(env)}: periodic evaluations", ylabel="success (IQM, 95 % CI)", ylim=(-0.02, 1.05))
        axes[1, j].set(xlabel="environment steps [thousands]", ylabel="cost (IQM, 95 % CI)", yscale="log")
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110)
    plt.close(fig)


def aggregate_dir(out, reps=10_000):
    """Re-aggregate a sweep directory from its ``trials.json`` (no Ray needed)."""
    out = Path(out)
    data = json.loads((out / "trials.json").read_text())
    rows = aggregate(data["trials"], tuple(data["spec"]["scenarios"]), reps=reps)
    write_outputs(out, rows, data["trials"])
    return rows


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def _load_config(path: Path) -> dict:
    text = path.read_text()
    if path.suffix == ".json":
        return json.loads(text)
    import tomllib

    return tomllib.loads(text)


#: keys of a --config file (and the deprecated spellings still read, with a note)
CONFIG_KEYS = ("env", "method", "seeds", "scenarios", "timesteps", "episodes", "episode_seed", "eval_freq",
               "periodic_episodes", "set", "name", "out")
_OLD_CONFIG_KEYS = {"eval_episodes": "episodes", "eval_seed": "episode_seed"}
PROG = "python -m controllers.sweep"


def build_parser():
    """The parser of ``python -m controllers.sweep`` (the :mod:`controllers.cli` vocabulary and
    its own options). Options left out are None, so that ``--config`` can fill them."""
    ap = cli.parser(PROG, __doc__)
    ap.add_argument("--config", type=Path, help="TOML or JSON file with the keys below (options override it)")
    cli.add_env(ap, default=None, help="tasks (default hawkmoth)")
    ap.add_argument("--method", nargs="+", help=f"RL algorithms {list(RL_METHODS)} and/or controllers "
                                                f"{list(CLASSICAL_METHODS)} (default ppo)")
    cli.add_seeds(ap, default=None, help="run seeds, one trial per seed, env and method (default 0-4)")
    ap.add_argument("--scenarios", nargs="+", help="evaluation scenarios (default nominal)")
    cli.add_timesteps(ap, help="RL training steps (default: each algorithm's tuned budget)")
    ap.add_argument("--episodes", type=cli.integer_type(1), default=None, metavar="N",
                    help="seeded episodes per scenario in a trial's final evaluation (default 100)")
    ap.add_argument("--episode-seed", type=cli.integer_type(0, cli.SEED_MAX), default=None, metavar="SEED",
                    help=f"seed of the first evaluation episode of run seed 0; seed s starts at "
                         f"SEED + {cli.EPISODE_SEED_STRIDE} s (default 20000)")
    ap.add_argument("--eval-freq", type=cli.integer_type(1), help="RL: report, evaluate and checkpoint every this many steps")
    ap.add_argument("--periodic-episodes", type=cli.integer_type(1), help="episodes per periodic evaluation (default 50)")
    ap.add_argument("--set", action="append", default=[], metavar="ALGO.KEY=VALUE",
                    help="train.py --set for one algorithm, e.g. ppo.learning_rate=1e-3 (repeatable; the algorithm "
                         "is required: a sweep may train several)")
    cli.add_out(ap, help="sweep directory (default sweeps/<name>)")
    cli.add_json(ap, help="also write the aggregated rows and the trials as strict JSON to PATH (-: stdout)")
    cli.add_no_progress(ap)
    ap.add_argument("--name", help="sweep name (default sweep-<time>)")
    ap.add_argument("--resume", type=Path, metavar="DIR", help="continue the interrupted sweep in DIR")
    ap.add_argument("--aggregate", type=Path, metavar="DIR", help="only re-aggregate DIR (no Ray)")
    ap.add_argument("--address", help="connect to a running Ray cluster (auto, ray://host:10001, host:6379)")
    ap.add_argument("--num-cpus", type=cli.integer_type(1), help="local Ray instance: CPUs (default all)")
    ap.add_argument("--cpus-per-trial", type=cli.number_type(0, lo_open=True), default=1.0)
    ap.add_argument("--max-failures", type=cli.integer_type(0), default=2, help="retries of a failing trial (default 2)")
    ap.add_argument("--max-concurrent", type=cli.integer_type(1), help="trials at once (default: as the CPUs allow)")
    ap.add_argument("--search", action="store_true", help="Optuna search with ASHA instead of the grid")
    ap.add_argument("--num-samples", type=cli.integer_type(1), default=8, help="--search: configurations to try")
    ap.add_argument("--search-seed", type=cli.integer_type(0, cli.SEED_MAX), default=0)
    ap.add_argument("--reps", type=cli.integer_type(1), default=10_000, help="bootstrap replicates (default 10000)")
    ap.add_argument("--verbose", action="store_true", help="Tune's own progress tables")
    ap.add_argument("--inject-fault", type=int, metavar="STEPS", help=argparse.SUPPRESS)  # tests: fail once
    cli.add_deprecated(ap, "--eval-episodes", "--episodes", "episodes", type=cli.integer_type(1))
    cli.add_deprecated(ap, "--eval-seed", "--episode-seed", "episode_seed", type=cli.integer_type(0, cli.SEED_MAX))
    return ap


def _write_json(path, rows, records=None):
    cli.write_json(path, {"rows": rows, **({} if records is None else {"trials": records})})


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)

    if args.aggregate is not None:
        if not (args.aggregate / "trials.json").is_file():
            ap.error(f"--aggregate {args.aggregate}: no trials.json there")
        rows = aggregate_dir(args.aggregate, reps=args.reps)
        print(markdown_table(rows))
        if args.json is not None:
            _write_json(args.json, rows)
        return cli.EXIT_OK
    if args.resume is not None:
        spec, out = None, args.resume
    else:
        try:
            conf = _load_config(args.config) if args.config else {}
        except (OSError, ValueError) as exc:  # (tomllib.TOMLDecodeError and JSONDecodeError are ValueErrors)
            ap.error(f"--config {args.config}: {exc}")
        if not isinstance(conf, dict):
            ap.error(f"--config {args.config}: expected a table of settings, got {type(conf).__name__}")
        for old, new in _OLD_CONFIG_KEYS.items():
            if old in conf:
                print(f"{ap.prog}: note: --config key {old!r} is deprecated, use {new!r}", file=sys.stderr)
                conf.setdefault(new, conf.pop(old))
        unknown = sorted(set(conf) - set(CONFIG_KEYS))
        if unknown:
            ap.error(f"--config {args.config}: unknown keys {unknown}; allowed {sorted(CONFIG_KEYS)}")
        overrides = {a: dict(v) for a, v in (conf.get("set") or {}).items()}
        try:
            sets = cli.parse_sets(args.set, algos=RL_METHODS)
        except ValueError as exc:
            ap.error(str(exc))
        if None in sets:
            ap.error(f"--set expects ALGO.KEY=VALUE (ALGO one of {', '.join(RL_METHODS)}), got "
                     f"{next(iter(sets[None]))}=...")
        for algo, kv in sets.items():
            overrides.setdefault(algo, {}).update(kv)
        pick = lambda opt, key, default: opt if opt is not None else conf.get(key, default)  # noqa: E731
        try:
            seeds = pick(args.seeds, "seeds", ["0-4"])
            seeds = [seeds] if isinstance(seeds, (str, int)) else seeds  # "0-4" or 3 in a config file
            spec = SweepSpec(envs=tuple(pick(args.env, "env", ["hawkmoth"])),
                             methods=tuple(pick(args.method, "method", ["ppo"])),
                             seeds=cli.parse_seeds(seeds) if any(isinstance(s, str) for s in seeds) else tuple(seeds),
                             scenarios=tuple(pick(args.scenarios, "scenarios", ["nominal"])),
                             timesteps=pick(args.timesteps, "timesteps", None),
                             eval_episodes=pick(args.episodes, "episodes", 100),
                             eval_seed=pick(args.episode_seed, "episode_seed", 20_000),
                             eval_freq=pick(args.eval_freq, "eval_freq", None),
                             periodic_episodes=pick(args.periodic_episodes, "periodic_episodes", 50),
                             overrides=overrides)
        except (ValueError, TypeError) as exc:
            ap.error(str(exc))
        name = args.name or conf.get("name") or time.strftime("sweep-%Y%m%d-%H%M%S")
        out = args.out or (Path(conf["out"]) if conf.get("out") else Path("sweeps") / name)
    try:
        res = run_sweep(spec, out, resume=args.resume is not None, address=args.address, num_cpus=args.num_cpus,
                        cpus_per_trial=args.cpus_per_trial, max_failures=args.max_failures,
                        max_concurrent=args.max_concurrent, search=args.search, num_samples=args.num_samples,
                        search_seed=args.search_seed, verbose=args.verbose, reps=args.reps,
                        fault={"after_timesteps": args.inject_fault} if args.inject_fault else None,
                        progress=not args.no_progress)
    except (FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return cli.EXIT_USAGE
    print()
    print(markdown_table(res.aggregate))
    if res.best:
        print(f"best configuration (objective {res.best['objective']:.4f}): python train.py --env {res.best['env']} "
              f"--algo {res.best['method']} {res.best['train_py']}")
    print(f"{res.message}; wrote {res.out}/aggregate.md, aggregate.json, trials.json, final.png, curves.png")
    if args.json is not None:
        _write_json(args.json, res.aggregate, res.trials)
    if res.interrupted:
        return cli.EXIT_INTERRUPTED
    return cli.EXIT_OK if res.success else cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(cli.run(main, prog=PROG))
