"""Evaluate policies on the flier environments.

``python -m controllers.evaluate`` compares open loop, averaged LQR, Floquet-LQR, LQI, MPC and
trained agents (any stable-baselines3 algorithm, or any object with ``predict``) on every
registered task (:data:`flapenv.registry.TASKS`: the regulation tasks and the tasks beyond
regulation, each design made around the task's target cycle; the controllers are those of
:mod:`controllers.registry`) —
success rate, mean time in the envelope, mean cost, control effort, robustness to gusts and
parameter randomisation, each with a 95 % confidence interval — and the closed-loop Floquet
multipliers each classical design predicts versus those measured on the full periodic model. It
writes a Markdown table, ``--json`` and plots (``--out``).

Examples::

    python -m controllers.evaluate                       # everything; agents: runs/<env>__<algo>/latest
    python -m controllers.evaluate --env hawkmoth --controllers agents --no-multipliers \\
        --agent runs/hawkmoth__sac/latest --agent runs/hawkmoth__td3__s0__20250101-120000
    python -m controllers.evaluate --agent 'runs/hawkmoth__sac__s*' --controllers agents   # seeds pooled
    python -m controllers.evaluate --env bird_climb --seeds 0-2 --episodes 50 --json - # 3 episode sets
    python -m controllers.evaluate --agent mypkg.policies:make_policy       # factory(env_id) -> predict()
    python -m controllers.evaluate --env bird --agent sac.zip --no-normalize # a model.save("sac.zip") of SB3
    python -m controllers.evaluate --agent hawkmoth_altitude:runs/x/model.zip  # the env of a bare model

Scenarios (:data:`SCENARIOS`): nominal, one 1 − cos gust, ±10 % parameters, and a large start (4
along the unstable Floquet mode) where the inputs saturate (MPC vs the LQRs).

Success: the flier stays inside the envelope for the whole episode and ends near the trim cycle:
the reward's weighted deviation ``sqrt(Σ wᵢ (δxᵢ/sᵢ)²) ≤ near`` at the last decision (default
0.5, the size of the default initial perturbation).

Agents: saved stable-baselines3 models and their ``VecNormalize`` statistics are pickles, which
can run any code when loaded: load them only from sources you trust. A model saved by
``train.py`` is loaded with the statistics saved with it, after both files are compared with the
SHA-256 record written beside them (``model.pair.json``), before either is unpickled; a pair
without a record (an earlier version's) is refused unless ``--trust-pickles``. Any other SB3
checkpoint, whatever its file name (``model.save("sac.zip")``), is loaded as named: with its
statistics ``--vecnormalize PATH``, or ``--no-normalize`` for a model trained without them (the
output says so). ``examples/sb3_factory.py`` shows the ``module:factory`` way.

Exit status: 0 done; 2 a bad command line or an agent that cannot be loaded (its module or
factory raised, it returns no ``predict``-policy, its files fail their hash record, its env is
ambiguous), before any evaluation starts; 1 evaluated, but a policy failed while acting (its
``predict`` raised or returned non-finite or wrongly shaped actions): its rows are marked
``failed`` (in the table and as ``"failed": message`` in the JSON) and the other rows are
reported as usual.

Confidence intervals (95 %): over the episodes of one policy, the Wilson score interval for the
success rate and Student's t interval for the mean cost and the mean time in the envelope; when
several training runs (seeds) of one algorithm on one env are given, the t interval over the
runs' own means (each run evaluated on the same seeded episodes).
"""

from __future__ import annotations

import functools
import glob
import importlib
import inspect
import json
import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import flapenv  # noqa: F401  (registers the ids)
from flapenv.registry import TASKS, alias_of
from flapenv.registry import task as task_spec
from flapenv.envs.control import ControlModel, as_control_model

from .. import cli
from .. import registry as controllers
from ..designs.averaged import averaged_design
from ..designs.linear import closed_loop_monodromy, floquet_lqr, task_weights
from ..agents.policy import SB3Policy
from ..agents.storage import (PAIRING, follows_pairing_rule, latest_pointer, resolve_model_path,
                              vecnormalize_path)
from .episodes import (CONSTRAINT_KEYS, OWN_KEYS, POOLED, PolicyError, evaluate_controller, pool_runs, t_interval,
                       wilson_interval)
from .gain_sweep import averaged_gain_sweep
from . import frequency as _frequency

__all__ = ["evaluate_controller", "wilson_interval", "t_interval", "pool_runs", "load_agent", "split_agent_spec",
           "AgentError", "PolicyError", "default_agents",
           "classical_designs", "summary_table", "SCENARIOS", "SCENARIO_KWARGS", "CONTROLLERS", "build_parser", "main"]


# ---------------------------------------------------------------------------------------------
# the scenarios
# ---------------------------------------------------------------------------------------------
_GUST = {
    # 1 − cos vertical gusts, onset at a random time early in the episode: hawkmoth 0.5 m/s
    # over 4 wingbeats (about half its hover induced velocity, sqrt(mg / 2ρπR²) ≈ 0.9 m/s);
    # bird 2 m/s over 2 wingbeats (about 10 % of its 19 m/s airspeed)
    "hawkmoth": {"gust": {"amplitude": 0.5, "duration": 0.152, "start_range": (0.0, 0.4)}},
    "bird": {"gust": {"amplitude": 2.0, "duration": 0.5, "start_range": (0.0, 2.5)}},
}
_RANDOMIZED = {
    "hawkmoth": {"randomize": {"mass": 0.1, "inertia": 0.1}},
    "bird": {"randomize": {"mass": 0.1, "inertia": 0.1, "root_offset": 0.005}},
}
#: MPC vs LQR where the inputs saturate: a start 4 (8 success radii) along the unstable Floquet
#: mode at the nominal authority. Measured (50 episodes): at 1.5-2 under 2 % of the action
#: components reach the bounds on either flier, at 4 the bird's Floquet LQR and MPC sit on a bound
#: in 9 % of them and the hawkmoth's averaged LQR in 18 % (it loses 84 % of the episodes), while
#: the hawkmoth's Floquet LQR stays below 1 % (its unstable pair is cheap to control).
_LARGE = {"perturbation": 4.0, "perturbation_direction": "unstable"}

#: env kwargs of each scenario per flier
SCENARIO_KWARGS = {
    "nominal": {"hawkmoth": {}, "bird": {}},
    "gust": _GUST,
    "randomized": _RANDOMIZED,
    "large_perturbation": {"hawkmoth": _LARGE, "bird": _LARGE},
}
#: scenarios: env kwargs per task alias, for the tasks that run the scenario
#: (:attr:`flapenv.registry.TaskSpec.scenarios`: the gust-schedule tasks have their gusts already)
SCENARIOS = {sc: {a: kw[s.flier] for a, s in TASKS.items() if sc in s.scenarios}
             for sc, kw in SCENARIO_KWARGS.items()}
#: across flapping frequency (the tasks whose flier has ``frequency_factor``): each classical
#: controller re-designed for, and every controller run at, the factors of
#: :data:`controllers.benchmark.frequency.FACTORS` (not run by default: ``--scenarios frequency``)
SCENARIOS["frequency"] = {a: {} for a, s in TASKS.items() if _frequency.applies(s)}
#: the scenarios run (and summarised) by default
DEFAULT_SCENARIOS = tuple(sc for sc in SCENARIOS if sc != "frequency")



def classical_designs(model, r_scale=None, multipliers=True):
    """Averaged LQR and Floquet-LQR of a ControlModel (or a task), with predicted and
    (``multipliers``) measured closed-loop multipliers:
    ``out["designs"][name] = (design, measured μ or None, residual)``, ``out["maps"]``,
    ``out["averaged_model"]``.

    The averaged LQR is designed from the averaged model only, in discrete time on its
    zero-order-held linearisation (:func:`controllers.designs.averaged.averaged_design`; hold and
    R from :data:`controllers.designs.averaged.AVERAGED_DLQR_SETTINGS`, ``r_scale`` overrides the
    R multiplier).
    """
    model = as_control_model(model)
    am, maps = model.averaged_model(), model.interval_maps()
    out = {"averaged_model": am, "maps": maps, "designs": {}}
    for des in (averaged_design(model, r_scale=r_scale, model=am), floquet_lqr(maps, *task_weights(model))):
        mu, resid = None, None
        if multipliers:
            mu, _, resid = closed_loop_monodromy(model, des.K, saturate=False)
        out["designs"][des.name] = (des, mu, resid)
    return out


def summary_table(data, scenarios=None):
    """The compact Markdown table of a saved evaluation (``--json`` output): per env and
    controller, success, mean cost and violation rate in each scenario (README's table)."""
    res = data["results"]
    scen = list(scenarios or DEFAULT_SCENARIOS)
    head = " / ".join(sc.replace("_perturbation", "") for sc in scen)
    names = {"averaged_lqi": "averaged LQI", "floquet_lqi": "Floquet LQI", "mpc": "MPC"}
    lines = [f"| env | controller | success {head} | mean cost {head} | violation rate {head} |",
             "|---|---|---|---|---|"]
    alias = {s.id: a for a, s in TASKS.items()}

    def cell(d, key, fmt):
        return "—" if d is None or d.get(key) is None else format(d[key], fmt)

    for env_id, rows in res.items():
        for key, r in rows.items():
            per = [r if sc == "nominal" else r.get(sc) for sc in scen]
            succ = " / ".join("—" if d is None else "failed" if d.get("success_rate") is None
                              else f"{100 * d['success_rate']:.0f}" for d in per) + " %"
            lines.append(f"| {alias.get(env_id, env_id)} | {names.get(key, key.replace('_', ' '))} | {succ} | "
                         f"{' / '.join(cell(d, 'mean_cost', '.3g') for d in per)} | "
                         f"{' / '.join(cell(d, 'violation_rate', '.3f') for d in per)} |")
    return "\n".join(lines) + "\n"



# ---------------------------------------------------------------------------------------------
# agents: saved SB3 runs of any algorithm, or a factory of predict()-objects
# ---------------------------------------------------------------------------------------------
#: the rows ``--controllers`` picks from: the classical controllers and the trained agents (the
#: names at import; the command reads the registry when it parses its arguments)
CONTROLLERS = (*controllers.names("classical"), "agents")
_FACTORY_RE = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")


class AgentError(ValueError):
    """An ``--agent`` that cannot be loaded: its module or factory failed, it returns no
    ``predict``-policy, or the env it belongs to cannot be told (exit 2)."""


def _exists(path) -> bool:
    """``Path(path).exists()``, False for a name the OS refuses (too long, a NUL character)."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


def split_agent_spec(spec):
    """``[LABEL=][ENV:]TARGET`` -> ``(label, env alias or None, target)``.

    ``ENV:`` is a task alias or full id of :data:`flapenv.registry.TASKS` (``hawkmoth_altitude:``,
    ``flapenv/HawkmothAltitude-v0:``): the env the agent was trained on, for a model whose run
    records none and whose spaces fit several tasks. A prefix that is not a task is part of the
    target (``module:factory``), and so is anything of an existing path."""
    label, _, rest = spec.rpartition("=") if "=" in spec and not _exists(spec) else ("", "", spec)
    head, colon, tail = rest.partition(":")
    env = None
    if colon and tail and not _exists(rest):
        try:
            env = task_spec(head).alias
            rest = tail
        except ValueError:
            env = None
    return label, env, rest


def _fits(policy, env_ids):
    """The envs of ``env_ids`` whose spaces an SB3 policy fits."""
    fits = []
    for e in env_ids:
        try:
            policy.check_compatible(*_spaces(e), e)
            fits.append(e)
        except ValueError:
            pass
    return fits


def _factory(target):
    mod_name, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(mod_name)
    except Exception as exc:  # ImportError, or whatever the module raises while it is imported
        raise AgentError(f"cannot import {mod_name}: {type(exc).__name__}: {exc}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise AgentError(f"{mod_name} has no {attr}") from None
    if not callable(obj):
        raise AgentError(f"{target} is not callable")
    return obj


def _call_factory(factory, target, env_id):
    try:
        takes_env = len(inspect.signature(factory).parameters) > 0
    except (TypeError, ValueError):
        takes_env = True
    try:
        pol = factory(env_id) if takes_env else factory()
    except Exception as exc:  # the user's code: name it and what it raised
        raise AgentError(f"{target}({env_id!r}) raised {type(exc).__name__}: {exc}") from None
    if not callable(getattr(pol, "predict", None)):
        raise AgentError(f"{target}({env_id!r}) returned {type(pol).__name__} {pol!r:.60}, which has no "
                         f"predict(obs, deterministic=True)")
    return pol


def _load_sb3(target, vecnormalize=None, no_normalize=False, trust_pickles=False):
    """An SB3 model as a policy, and a note for the output (or None): with the statistics paired
    with it (checked against its hash record), the statistics named, or none."""
    if vecnormalize is not None and no_normalize:
        raise AgentError("--vecnormalize and --no-normalize exclude each other")
    mp = resolve_model_path(target)
    if vecnormalize is None and not no_normalize:
        if not follows_pairing_rule(mp):
            raise FileNotFoundError(
                f"{mp} has no statistics paired with it by name ({PAIRING}): name them with --vecnormalize PATH, "
                f"or give --no-normalize for a model trained without VecNormalize")
        return SB3Policy.from_run(mp, trust_pickles=trust_pickles), None
    if no_normalize:
        if follows_pairing_rule(mp) and vecnormalize_path(mp).is_file():
            raise AgentError(f"{mp} was saved with the statistics {vecnormalize_path(mp)}: with --no-normalize it "
                             f"would act on unnormalised observations; leave --no-normalize out")
        pol = SB3Policy.load(mp)
        return pol, (f"{pol.name} of {mp} acts on raw observations (--no-normalize: a model trained without "
                     f"VecNormalize statistics)")
    pol = SB3Policy.load(mp, vecnormalize)
    return pol, f"{pol.name} of {mp} normalises its observations with {vecnormalize} (--vecnormalize)"


def load_agent(spec, env_ids, *, vecnormalize=None, no_normalize=False, trust_pickles=False):
    """The policies an ``--agent`` spec names, as ``[(env_id, label, policy), ...]``.

    ``spec`` is ``[LABEL=][ENV:]PATH`` — a run directory, a ``latest`` pointer, or a model
    ``.zip`` of any stable-baselines3 algorithm (the algorithm read from the run or the model
    file) — or ``[LABEL=][ENV:]module:factory``, where ``factory(env_id)`` (or ``factory()``)
    returns an object with ``predict(obs, deterministic=True) -> (actions, state)`` for a batch of
    observations; it is evaluated on every env of ``env_ids`` (with ``ENV:``, on that one).
    Labels default to the algorithm name (``PPO``, ``SAC``, ...) or the factory's ``name``
    attribute or ``module:factory``.

    A model is loaded with the ``VecNormalize`` statistics paired with it by name, after both
    files are compared with the hash record saved with them (a pair without a record is refused
    unless ``trust_pickles``: they are pickles, which can run code when loaded); or, for any SB3
    checkpoint whatever its name, with the statistics file ``vecnormalize``, or none
    (``no_normalize``: a model trained without statistics).

    The env of an SB3 model: ``ENV:``, else the ``env_id`` its run records, else the only env of
    ``env_ids`` whose spaces it fits.

    Raises FileNotFoundError / ValueError (:class:`AgentError`, :class:`UnrecordedPickle`) /
    TypeError naming the problem — among them a model whose env cannot be told (its spaces fit
    several of ``env_ids``: name it with ``ENV:``); an agent of an env outside ``env_ids`` gives
    ``[]``.
    """
    return _load_agent(spec, env_ids, vecnormalize=vecnormalize, no_normalize=no_normalize,
                       trust_pickles=trust_pickles)[0]


def _load_agent(spec, env_ids, *, vecnormalize=None, no_normalize=False, trust_pickles=False):
    """:func:`load_agent`, and a note for the output (why it is left out, how it was loaded) or None."""
    label, env, target = split_agent_spec(spec)
    pinned = None if env is None else task_spec(env).id
    aliases = ", ".join(alias_of(e) for e in env_ids)
    if _FACTORY_RE.fullmatch(target) and not _exists(target):
        wanted = env_ids if pinned is None else [e for e in env_ids if e == pinned]
        if not wanted:
            return [], f"for {env}, which is not among --env {aliases}; left out"
        factory = _factory(target)
        out = []
        for e in wanted:
            pol = _call_factory(factory, target, e)
            out.append((e, label or getattr(pol, "name", None) or target, pol))
        return out, None
    pol, note = _load_sb3(target, vecnormalize, no_normalize, trust_pickles)
    recorded = pol.meta.get("env_id")
    if pinned is not None:
        if recorded and recorded != pinned:
            raise AgentError(f"{pol.source} was trained on {recorded} (its run's summary), not on {pinned}")
        env_id = pinned
    elif recorded:
        env_id = recorded
    else:
        fits = _fits(pol, env_ids)
        if not fits:
            return [], f"its observation and action shapes fit none of --env {aliases}; left out"
        if len(fits) > 1:
            named = ", ".join(alias_of(e) for e in fits)
            raise AgentError(
                f"the env of {pol.source} is ambiguous: its run records none and its spaces fit {named}; name the "
                f"one it was trained on with an ENV: prefix, e.g. --agent {label + '=' if label else ''}"
                f"{alias_of(fits[0])}:{target}, or evaluate a single --env")
        env_id = fits[0]
    if env_id not in env_ids:
        return [], f"trained on {env_id}, which is not among --env {aliases}; left out"
    pol.check_compatible(*_spaces(env_id), env_id)
    pol.name = label or pol.name
    return [(env_id, pol.name, pol)], note


def _expand_agents(specs):
    """``--agent`` values with shell-style patterns (``'runs/hawkmoth__ppo__s*'``, quoted so that
    the shell leaves them) expanded to the matching paths, sorted; a spec that names an existing
    path, or matches nothing, is kept as it is (and refused later if it is not an agent)."""
    out = []
    for spec in specs:
        label, env, target = split_agent_spec(spec)
        prefix = (f"{label}=" if label else "") + (f"{env}:" if env else "")
        matches = sorted(glob.glob(target)) if glob.has_magic(target) and not _exists(target) else []
        out += [f"{prefix}{m}" for m in matches] or [spec]
    return out


@functools.lru_cache(maxsize=None)
def _spaces(env_id):
    env = gym.make(env_id)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def default_agents(alias, runs, *, trust_pickles=False):
    """The latest saved run of each trained controller (:func:`controllers.registry.names`
    ``("trained")``) on env ``alias``: ``<runs>/<alias>__<algo>/latest``. Returns
    ``[(label, policy), ...]``; raises like :func:`load_agent` for a run it cannot evaluate
    faithfully (no statistics, another env, no hash record and not ``trust_pickles``)."""
    env_id = task_spec(alias).id
    out = []
    for algo in controllers.names("trained"):
        ptr = latest_pointer(runs, alias, algo)
        if not (ptr.is_symlink() or ptr.exists()):  # train.py names runs of ids without an alias by the id
            ptr = latest_pointer(runs, env_id.replace("/", "_"), algo)
        if ptr.is_symlink() or ptr.exists():
            pol = controllers.controller(algo).load(ptr, env_id=env_id, trust_pickles=trust_pickles)
            out.append((pol.name, pol))
    return out


def _pct(r, key="success_rate"):
    lo, hi = r.get(key + "_ci95", (float("nan"),) * 2)
    ci = f" [{lo:.0%}, {hi:.0%}]" if np.isfinite(lo) else ""
    return f"{r[key]:.0%}{ci}"


def _num(r, key, ci_key, fmt):
    lo, hi = r.get(ci_key, (float("nan"),) * 2)
    ci = f" [{lo:{fmt}}, {hi:{fmt}}]" if np.isfinite(lo) else ""
    return f"{r[key]:{fmt}}{ci}"


def build_parser():
    """The command line (the vocabulary of :mod:`controllers.cli`)."""
    ap = cli.parser("python -m controllers.evaluate", __doc__)
    cli.add_env(ap, default=tuple(TASKS), help="tasks to evaluate on")
    cli.add_seeds(ap, help="episode sets: seed s evaluates on the episodes from --episode-seed + "
                           f"{cli.EPISODE_SEED_STRIDE} s; several seeds are pooled")
    cli.add_episodes(ap, help="seeded episodes per controller, scenario and seed")
    cli.add_episode_seed(ap, default=20_000)
    cli.add_out(ap, kind="dir", help="directory for the figures (multipliers, trajectories, gain sweep)")
    cli.add_json(ap)
    cli.add_no_progress(ap)
    cli.add_threads(ap)
    rows = (*controllers.names("classical"), "agents")  # read now: a controller registered later is a row too
    ap.add_argument("--controllers", nargs="+", default=list(rows), choices=rows,
                    help="which rows to run (default: all): the classical controllers of controllers.registry, "
                         "and the trained agents")
    ap.add_argument("--agent", action="append", default=None, metavar="[LABEL=][ENV:]RUN|MODEL.zip|module:factory",
                    help="an agent to evaluate (repeatable): a train.py run directory or latest pointer, or a "
                         "stable-baselines3 model .zip of any algorithm and any file name (a train.py model is loaded "
                         "with the VecNormalize statistics saved with it; any other with --vecnormalize or "
                         "--no-normalize; a quoted pattern such as 'runs/hawkmoth__ppo__s*' adds every match), or "
                         "module:factory returning a predict()-policy (examples/sb3_factory.py loads an SB3 model). "
                         "ENV: (a task alias or id, e.g. hawkmoth_altitude:model.zip) names the env a model was "
                         "trained on when its run records none and its spaces fit several tasks. Runs of one "
                         "algorithm on one env are pooled over seeds. Default: <runs>/<env>__<algo>/latest for "
                         "ppo, sac, td3")
    norm = ap.add_mutually_exclusive_group()
    norm.add_argument("--vecnormalize", type=Path, metavar="PATH",
                      help="the VecNormalize statistics (.pkl) of the --agent model, for a model saved outside "
                           "train.py (loaded as named: a pickle, only from a trusted source)")
    norm.add_argument("--no-normalize", action="store_true",
                      help="the --agent models were trained without VecNormalize statistics: they act on raw "
                           "observations (said in the output)")
    cli.add_trust_pickles(ap)
    ap.add_argument("--runs", dest="runs", type=Path, default=Path("runs"),
                    help="where train.py keeps its runs (default runs)")
    ap.add_argument("--no-multipliers", action="store_true", help="skip the closed-loop Floquet multiplier analysis")
    ap.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), choices=list(SCENARIOS),
                    help="default: all but frequency (which re-designs and runs every controller at "
                         f"{', '.join(f'{f:g}x' for f in _frequency.FACTORS)} the hawkmoth's wingbeat frequency)")
    ap.add_argument("--summary", type=Path, metavar="JSON",
                    help="only print the compact table (success, cost, violation rate per scenario) of a saved --json")
    cli.add_deprecated(ap, "--seed", "--episode-seed", "episode_seed", type=cli.integer_type(0, cli.SEED_MAX))
    cli.add_deprecated(ap, "--figures", "--out", "out", type=cli.output_type(directory=True))
    return ap


def main(argv=None):
    """Run the evaluation command; returns its exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.summary is not None:
        try:
            data = json.loads(args.summary.read_text())
        except (OSError, ValueError) as exc:
            ap.error(f"--summary {args.summary}: {exc}")
        try:
            table = summary_table(data)
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            ap.error(f"--summary {args.summary}: not a --json file of this tool ({type(exc).__name__}: {exc})")
        print(table)
        return cli.EXIT_OK
    episode_seeds = [cli.episode_seed(args.episode_seed, s) for s in args.seeds]
    # with --json - the JSON is the output: the tables and notes go to stderr
    say = functools.partial(print, file=sys.stderr if str(args.json) == "-" else sys.stdout)
    env_ids = [task_spec(a).id for a in args.env]
    ctrl = set(args.controllers)
    agents = {e: {} for e in env_ids}  # env_id -> label -> [policy per run]
    who = {}  # id(policy) -> how the failure of an agent names it
    if (args.vecnormalize is not None or args.no_normalize) and not args.agent:
        ap.error("--vecnormalize / --no-normalize apply to the models of --agent: give --agent MODEL.zip")
    if "agents" in ctrl:  # before the (slow) designs: refuse a bad run at once
        if args.agent:
            specs = _expand_agents(args.agent)
            if args.vecnormalize is not None and len(specs) > 1:
                ap.error(f"--vecnormalize names the statistics of one model, got {len(specs)} agents")
            for spec in specs:
                try:
                    found, note = _load_agent(spec, env_ids, vecnormalize=args.vecnormalize,
                                              no_normalize=args.no_normalize, trust_pickles=args.trust_pickles)
                except Exception as exc:  # the agent's files or code: a usage error naming it, no traceback
                    ap.error(f"--agent {spec}: {_reason(exc)}")
                if note:
                    say(f"(--agent {spec}: {note})")
                for env_id, label, pol in found:
                    agents[env_id].setdefault(label, []).append(pol)
                    who[id(pol)] = f"--agent {spec}"
        else:
            for alias in args.env:
                try:
                    found = default_agents(alias, args.runs, trust_pickles=args.trust_pickles)
                except Exception as exc:
                    ap.error(f"agent for {alias}: {_reason(exc)}")
                if not found:
                    say(f"(no trained agent for {alias}: no {args.runs}/{alias}__<algo>/latest; run train.py first)")
                for label, pol in found:
                    agents[task_spec(alias).id].setdefault(label, []).append(pol)
                    who[id(pol)] = f"{label} ({getattr(pol, 'source', None) or alias})"

    classical = [c for c in controllers.names("classical") if c in ctrl]
    total = sum((sum(controllers.controller(c).supports(a) for c in classical) + sum(len(v) for v in agents[e].values()))
                * sum(a in SCENARIOS[sc] for sc in args.scenarios) for a, e in zip(args.env, env_ids)) * len(episode_seeds)
    bar = tqdm(total=total, unit="eval", disable=True if args.no_progress else None)
    results, multipliers, lines = {}, {}, []
    for alias in args.env:
        env_id = task_spec(alias).id
        env = gym.make(env_id).unwrapped
        model = ControlModel.from_env(env)
        env.close()
        rows = {}  # key -> (label, [policies])
        specs = {}  # key -> controller entry (re-designed per factor by the frequency scenario)
        bar.set_description(f"{alias}: designs")
        for name in classical:
            spec = controllers.controller(name)
            if spec.supports(model):
                rows[spec.key] = (spec.label, [spec.build(model)])
                specs[spec.key] = spec
        if not args.no_multipliers:
            cd = classical_designs(model, multipliers=True)
            multipliers[env_id] = _multipliers(model, cd, sweep=alias in ("hawkmoth", "bird"))
        mult = multipliers.get(env_id)
        for label, pols in agents[env_id].items():
            rows[label.replace(" ", "_")] = (label, pols)
        res_env = {}
        for key, (label, pols) in rows.items():
            res_env[key] = {}
            for sc in args.scenarios:
                if alias not in SCENARIOS[sc]:
                    continue
                bar.set_description(f"{alias}: {label}, {sc}")
                if sc == "frequency":
                    per_f = _frequency.frequency_scenario(env_id, args.episodes, episode_seeds[0],
                                                          controller=specs.get(key), policy=pols[0],
                                                          num_threads=args.threads)
                    res_env[key][sc] = {f"x{f:g}": {k: r[k] for k in (*POOLED, *POOLED.values(), *CONSTRAINT_KEYS)
                                                    if k in r} for f, r in per_f.items()}
                    lines += [(env_id, label, f"frequency {f:g}x", r) for f, r in per_f.items()]
                    bar.update(len(pols) * len(episode_seeds))
                    continue
                per_run, sources = [], []
                name = label if len(pols) == 1 else f"{label} ({len(pols)} runs)"
                try:
                    for pol in pols:
                        for es in episode_seeds:
                            per_run.append(evaluate_controller(pol, env_id, args.episodes, seed=es,
                                                               env_kwargs=SCENARIOS[sc][alias],
                                                               record=1 if sc == "nominal" else 0,
                                                               name=who.get(id(pol), label),
                                                               num_threads=args.threads))
                            sources.append({"source": getattr(pol, "source", None), "episode_seed": es})
                            bar.update(1)
                except PolicyError as exc:  # this row fails; the others are still evaluated and reported
                    bar.update(len(pols) * len(episode_seeds) - len(per_run))
                    failed = {"failed": str(exc)}
                    if sc == "nominal":
                        res_env[key].update(failed)
                    else:
                        res_env[key][sc] = failed
                    lines.append((env_id, name, sc, failed))
                    continue
                trajs = [r.pop("trajectories", None) for r in per_run]
                r = pool_runs(per_run)
                if len(per_run) > 1:
                    r["per_run"] = [dict(**src, **{k: x[k] for k in POOLED}) for src, x in zip(sources, per_run)]
                if sc == "nominal":
                    res_env[key].update({k: v for k, v in r.items() if k != "dt"})
                    res_env[key]["_trajectory"] = trajs[0]
                else:
                    res_env[key][sc] = {k: r[k] for k in (*POOLED, *POOLED.values(), *CONSTRAINT_KEYS, *OWN_KEYS)
                                        if k in r}
                lines.append((env_id, name, sc, r))
        results[env_id] = res_env
        if args.out:
            _figures(args.out, alias, model, mult, res_env)
    bar.close()

    say("| env | controller | scenario | success [95 % CI] | time in envelope [s] | mean cost [95 % CI] | mean effort "
          "| violation rate | worst margin (mean / min) |")
    say("|---|---|---|---|---|---|---|---|---|")
    nan = float("nan")
    failures = [(env_id, name, sc, r["failed"]) for env_id, name, sc, r in lines if "failed" in r]
    for env_id, name, sc, r in lines:
        if "failed" in r:
            say(f"| {env_id} | {name} | {sc} | failed | — | — | — | — | — |")
            continue
        say(f"| {env_id} | {name} | {sc} | {_pct(r)} | {r['mean_time_in_envelope_s']:.2f} / {r['episode_s']:.2f} | "
              f"{_num(r, 'mean_cost', 'mean_cost_ci95', '.3g')} | {r['mean_effort']:.4f} | "
              f"{r.get('violation_rate', nan):.3f} | {r.get('mean_worst_margin', nan):.2f} / "
              f"{r.get('min_worst_margin', nan):.2f} |")
    own = [(e, n, r) for e, n, sc, r in lines if "success_rate_own_cycle" in r and sc == "randomized"]
    if own:
        say("\nRandomised animals: success against the nominal cycle and against each animal's own trim cycle")
        say("| env | controller | success (nominal cycle) | success (own cycle) |")
        say("|---|---|---|---|")
        for env_id, name, r in own:
            say(f"| {env_id} | {name} | {_pct(r)} | {_pct(r, 'success_rate_own_cycle')} |")
    if any(" runs)" in ln[1] for ln in lines):
        say("(n runs: mean over the training runs, 95 % t interval over the runs)")
    if multipliers:
        say("\nClosed-loop Floquet multipliers (spectral radius): predicted by the design vs measured on the full model")
        say("| env | controller | predicted | measured |")
        say("|---|---|---|---|")
    for env_id, mult in multipliers.items():
        ol = mult["open_loop"]
        say(f"| {env_id} | open loop (averaged vs Floquet) | {np.max(np.abs(ol['averaged_predicted_multipliers'])):.4f} | "
              f"{np.max(np.abs(ol['floquet'])):.4f} |")
        for name in ("averaged LQR", "Floquet LQR"):
            m = mult[name]
            say(f"| {env_id} | {name} | {m['predicted_spectral_radius']:.4f} | {m['measured_spectral_radius']:.4f} |")
        for s in mult.get("averaged_LQR_gain_sweep", ()):
            say(f"| {env_id} | averaged LQR, hold T/{s['hold']}, R × {s['R_scale']:g} | {s['predicted_spectral_radius']:.4f} | "
                  f"{s['measured_spectral_radius']:.4f} |")
    if args.json:
        clean = {e: {c: {k: v for k, v in d.items() if not k.startswith("_")} for c, d in r.items()} for e, r in results.items()}
        cli.write_json(args.json, {"results": clean, "multipliers": multipliers, "episodes": args.episodes,
                                   "seed": episode_seeds[0], "episode_seeds": episode_seeds})
        if str(args.json) != "-":
            say(f"\nwrote {args.json}")
    for env_id, name, sc, why in failures:
        print(f"{ap.prog}: {name} on {env_id}, {sc}: failed: {why}", file=sys.stderr)
    return cli.EXIT_FAILED if failures else cli.EXIT_OK


def _reason(exc):
    """The message of an exception met while loading an agent (its type too when it is not
    one of the expected ones)."""
    if isinstance(exc, (FileNotFoundError, ValueError, ImportError, AttributeError, TypeError)):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def _multipliers(task, cd, sweep=True):
    """Open-loop, designed and measured closed-loop multipliers, and (``sweep``) the averaged-LQR
    gain sweep (where averaging mispredicts: higher gain, smaller R)."""
    am = cd["averaged_model"]
    T = task.trim.period
    mult = {"open_loop": {"floquet": task.trim.multipliers, "floquet_exponents": task.trim.exponents,
                          "averaged_eigenvalues": am.eigenvalues,
                          "averaged_predicted_multipliers": np.exp(am.eigenvalues * T)}}
    for name, (des, mu, resid) in cd["designs"].items():
        mult[name] = {"predicted": des.predicted_multipliers, "measured": mu,
                      "predicted_spectral_radius": float(np.max(np.abs(des.predicted_multipliers))),
                      "measured_spectral_radius": float(np.max(np.abs(mu))), "fixed_point_residual": resid}
    if not sweep:
        return mult
    sweep = [{"R_scale": r["R_scale"], "hold": r["hold"], "predicted_spectral_radius": r["predicted"],
              "measured_spectral_radius": r["measured"], "predicted": r["predicted_multipliers"],
              "measured": r["measured_multipliers"]}
             for r in averaged_gain_sweep(task, model=am, holds=None)]
    mult["averaged_LQR_gain_sweep"] = sweep
    return mult


def _figures(out, alias, task, mult, res_env):
    """The multiplier and gain-sweep plots (when ``mult``) and the trajectories."""
    import matplotlib  # optional, heavy: only for --figures

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    if mult is not None:
        fig, ax = plt.subplots(1, 2, figsize=(11, 5))
        th = np.linspace(0, 2 * np.pi, 200)
        for a in ax:
            a.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
            a.set_aspect("equal")
            a.axhline(0, color="0.85", lw=0.5)
            a.axvline(0, color="0.85", lw=0.5)
            a.set_xlabel("Re μ")
            a.set_ylabel("Im μ")
        ol = mult["open_loop"]
        ax[0].plot(ol["floquet"].real, ol["floquet"].imag, "ko", label="Floquet (full model)")
        ax[0].plot(ol["averaged_predicted_multipliers"].real, ol["averaged_predicted_multipliers"].imag, "rx", ms=9,
                   label="exp(λ_avg T) (averaged)")
        ax[0].set_title(f"{alias}: open loop")
        for name, mk in (("averaged LQR", "s"), ("Floquet LQR", "^")):
            m = mult[name]
            ax[1].plot(m["predicted"].real, m["predicted"].imag, mk, mfc="none", ms=9, label=f"{name}: predicted")
            ax[1].plot(m["measured"].real, m["measured"].imag, mk, ms=5, label=f"{name}: measured")
        ax[1].set_title(f"{alias}: closed loop")
        for a in ax:
            a.legend(fontsize=8, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / f"{alias}_multipliers.png", dpi=120)
        plt.close(fig)

    fig, axs = plt.subplots(task.n_state, 1, figsize=(8, 1.8 * task.n_state), sharex=True)
    for name, r in res_env.items():
        tr = r.get("_trajectory")
        if tr is None:
            continue
        t = np.arange(tr.shape[0]) * r["episode_s"] / tr.shape[0]
        for i, a in enumerate(axs):
            a.plot(t, tr[:, 0, i], label=name.replace("_", " "))
    for i, a in enumerate(axs):
        a.axhline(0, color="k", lw=0.8)
        a.set_ylabel(f"δ{task.state_names[i]}")
    axs[0].legend(fontsize=8, ncol=4)
    axs[0].set_title(f"{alias}: deviation from the trim cycle (one seeded episode)")
    axs[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / f"{alias}_trajectories.png", dpi=120)
    plt.close(fig)

    if mult is None:
        return
    sw = mult.get("averaged_LQR_gain_sweep")
    if not sw:
        return
    fig, a = plt.subplots(figsize=(5, 3.5))
    for hold in sorted({s["hold"] for s in sw}):
        ss = [s for s in sw if s["hold"] == hold]
        rs = [s["R_scale"] for s in ss]
        ln, = a.semilogx(rs, [s["predicted_spectral_radius"] for s in ss], "o--", label=f"predicted, hold T/{hold}")
        a.semilogx(rs, [s["measured_spectral_radius"] for s in ss], "s-", color=ln.get_color(),
                   label=f"measured (full model), hold T/{hold}")
    a.set_yscale("log")
    a.axhline(1, color="k", lw=0.8)
    a.invert_xaxis()
    a.set_xlabel("R scale (→ higher gain)")
    a.set_ylabel("closed-loop spectral radius")
    a.set_title(f"{alias}: averaged LQR")
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"{alias}_gain_sweep.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(cli.run(main, prog="python -m controllers.evaluate"))
