"""Train a stable-baselines3 agent (PPO, SAC or TD3) on a flapenv environment.

The code of ``train.py`` (which only calls :func:`main`), kept in the package so that Ray
workers and other programs can import it. ``python train.py`` with no arguments is the
project's main job: PPO on the hawkmoth hover
(``flapenv/HawkmothHover-v0``) on the native batched vector environment, evaluated periodically
on 100 seeded episodes, with checkpoints, the policy and its normalisation statistics saved at the
end with a ``summary.json`` of the final evaluation. The tuned configurations of every algorithm
and env are :data:`controllers.agents.configs.CONFIGS` (documented there, benchmarked in
``tests/benchmarks/test_rl_bench.py``).

Examples::

    python train.py                                   # PPO, hawkmoth
    python train.py --algo sac                        # SAC, hawkmoth (the native vector env, 8 members)
    python train.py --algo td3 --env bird --seeds 1
    python train.py --resume runs/hawkmoth__ppo/latest            # continue an interrupted run to its target
    python train.py --resume runs/hawkmoth__ppo/latest/checkpoints/ppo_200000_steps.zip --fork
    python train.py --resume runs/hawkmoth__ppo/latest --env hawkmoth_altitude --fork   # a new run from it
    python train.py --tensorboard                     # TensorBoard logs in <run>/tb (tensorboard --logdir runs)
    python train.py --set learning_rate=1e-3 --set net_arch=128,128   # override tuned settings

Many seeds, algorithms and envs at once, on this machine or a Ray cluster: ``python -m
controllers.sweep`` (each trial runs :func:`controllers.agents.training.main` in-process).

Run directories never collide: without ``--out`` each run gets
``runs/<env>__<algo>__s<seed>__<YYYYmmdd-HHMMSS>/`` and, once it has saved its model,
``runs/<env>__<algo>/latest`` points at it (a symlink, or a one-line text file holding the
relative path where symlinks fail); ``--out DIR`` writes exactly ``DIR`` (and moves no
pointer). ``--resume`` and ``python -m controllers.evaluate --agent`` accept a run directory, a
``latest`` pointer or a model file. A run directory holds::

    model.zip, vecnormalize.pkl            the policy and its VecNormalize statistics (a pair)
    replay_buffer.pkl                      SAC/TD3: the replay buffer of model.zip (for --resume)
    best_model.zip, best_vecnormalize.pkl  best periodic evaluation (strictly higher success rate)
    checkpoints/<algo>_<N>_steps.zip, checkpoints/<algo>_vecnormalize_<N>_steps.pkl
    progress.json                          run settings and the evaluation history, kept current
    summary.json                           saved with model.zip: final evaluation, history, config,
                                           SHA-256 of the files; "status": "complete", "saved"
                                           (final evaluation pending), "interrupted" or "failed"
    tb/                                    with --tensorboard: SB3's and the project's metrics
    .lock                                  held (flock) by the live run, holds its pid

Guarantees: a directory is written by one live run at a time (a second run on it refuses);
every save is one transaction: the files of a pair (model, statistics, replay buffer) and, for
the final save, ``summary.json`` are all written to temporary files first and renamed over the
old ones only when every one of them is on disk, so a full disk or an unwritable directory at
any save (checkpoint, best model, final save, summary) leaves the previous state exactly as it
was, loadable and resumable, and no stray file; each model file is paired with its
statistics by name (:func:`controllers.agents.storage.vecnormalize_path`) and by the model's SHA-256 recorded in
the statistics (and in the replay buffer); a fresh run refuses a directory that already holds a
run unless ``--overwrite``; Ctrl-C (SIGINT, or SIGTERM) stops training at the next environment
step, saves the model, its statistics (and replay buffer) and a summary marked
``"interrupted": true``, prints the command to resume and exits with 130 (143 for SIGTERM);
Ctrl-C during an evaluation abandons that evaluation. A run refused because another live run
holds ``--out`` exits with 3, other refusals with 2 (the exit codes of :mod:`controllers.cli`);
every output location (``--out``, ``--tensorboard``, ``--json``) and the settings (ranges of
:func:`controllers.agents.configs.with_overrides`, ``env_kwargs`` by building one env) are
checked before any work starts. A run that fails exits with 1 and says why: a save that could not
be written (nothing of it landed; the run stops there), or training that died (an exception, or
policy parameters that became NaN): with finite parameters the model is saved as usual with
``"status": "failed"``, with non-finite ones nothing replaces the previous model and the
failure, with the newest checkpoint, is recorded in ``summary.json`` (a fresh run) or
``progress.json`` (a resumed one).
``--json PATH`` also writes the summary there. JSON files are strict: an undefined value
(e.g. ``mean_final_deviation`` when every evaluation episode terminated) is ``null``, never
``NaN``.

``--resume`` takes a run directory or pointer (its ``model.zip``), ``model.zip``,
``best_model.zip`` or a checkpoint, and always loads the statistics paired with that file (or
refuses). A resume never overwrites a later model and never relabels a run: it continues the
run's task and algorithm (another ``--env`` needs ``--fork``: a new run directory, beside the
resumed one, with its own ``latest`` pointer), and from an earlier model of a run that went on
(``best_model.zip``, an older checkpoint) it refuses to write into that run's directory unless
``--fork`` or another ``--out``. A ``latest`` pointer names the last run that saved a final
model: resuming a finished run refuses unless ``--timesteps`` asks for more (and says which run it
is, and which later run saved only checkpoints); a run directory without ``model.zip`` names its
newest checkpoint to resume from; SAC/TD3 resumed from ``model.zip`` continue with its replay buffer, from any other
file with an empty one (refilled for ``learning_starts`` steps before the updates resume).
Resuming into the run's own directory (the default ``--out`` then) keeps its evaluation history
and its best model (replaced only by a strictly better evaluation), and evaluates / checkpoints at
the next multiple of the frequencies, never several times back to back.

Progress: on a terminal a progress bar; when stdout is not a terminal (CI logs, ``nohup``) one
line every ``--progress-every`` seconds (steps, steps/s, elapsed time, success of the last
periodic evaluation). With ``--tensorboard``, the periodic and the final evaluations
(``eval/success_rate``, ``eval/time_in_envelope_s``, ``eval/mean_cost``, ``eval/mean_effort``) are
logged next to SB3's own scalars (``rollout/success_rate`` is the training episodes'
``info["is_success"]``); a resumed run goes on logging where it logged before, without
``--tensorboard`` given again. A resumed run reports its training time over all its segments.

Trust: model and statistics files (``.zip``, ``.pkl``) are pickles; loading one can run any code
its maker put in it. Resume (and evaluate) only files from sources you trust.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import signal
import sys
import time
from pathlib import Path

import flapenv.registry as registry
from flapenv.jsonio import dumps as _dumps, write_atomic

from controllers import cli
from controllers.benchmark.episodes import evaluate_controller

from .builders import make_model, make_training_env
from .configs import ALGOS, config_dict, config_for, with_overrides
from .policy import SB3Policy
from .storage import (RUN_FILES, RUN_NAME_RE, RUNS, RunError, RunLocked, acquire_lock, detect_algo,  # noqa: F401
                      existing_run_files, latest_pointer, load_pair, newest_checkpoint, pair_files, point_latest,
                      policy_digest, read_pointer, resolve_model_path, run_dir_of, run_metadata, save_pair, saved_steps,
                      sha256, vecnormalize_path, write_files)

__all__ = ["main", "parse_args", "dumps", "Signals", "EXIT_LOCKED"]

PROG = "train.py"
SEED_MAX = cli.SEED_MAX
EXIT_LOCKED = cli.EXIT_LOCKED  # exit status when --out is held by another live run (2: other refusals, as argparse)


def dumps(obj) -> bytes:
    """Strict JSON of a run file (:func:`flapenv.jsonio.dumps`), as bytes."""
    return _dumps(obj).encode()


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def build_parser():
    """The parser of ``train.py`` (the :mod:`controllers.cli` vocabulary and its own options)."""
    ap = cli.parser(PROG, __doc__)
    ap.add_argument("--algo", choices=ALGOS, default=None, help="default ppo, or the resumed run's")
    cli.add_env(ap, many=False, default=None, help="the task (default hawkmoth, or the resumed run's)")
    cli.add_seeds(ap, many=False, default=None,
                  help="the seed of the run (training; its evaluations use the episodes 10000 + SEED, ...; "
                       "default: the resumed run's, else 0)")
    cli.add_timesteps(ap, help="total environment steps of the run, counted from 0 (on --resume: including the steps "
                               "already done; default: the resumed run's target, else the config's)")
    ap.add_argument("--n-envs", type=cli.integer_type(1), default=None,
                    help="parallel envs (default: the resumed run's, else the config's)")
    cli.add_out(ap, help="run directory, written exactly (default: a new runs/<env>__<algo>__s<seed>__<time>, or "
                         "with --resume the resumed run's directory)")
    ap.add_argument("--overwrite", action="store_true", help="replace the run already in --out (a fresh run refuses otherwise)")
    ap.add_argument("--eval-freq", type=cli.integer_type(0), default=None,
                    help="evaluate every this many steps (0: never; default: the config's); at most once per vector step")
    cli.add_episodes(ap, default=100, help="seeded episodes of each evaluation (periodic and final)")
    ap.add_argument("--checkpoint-freq", type=cli.integer_type(0), default=None,
                    help="checkpoint every this many steps (0: never; default: the config's)")
    ap.add_argument("--tensorboard", nargs="?", const="", default=None, metavar="DIR",
                    help="write TensorBoard logs to DIR (default <out>/tb)")
    ap.add_argument("--resume", type=Path, default=None,
                    help="run directory, latest pointer, model.zip, best_model.zip or checkpoint .zip to continue from "
                         "(a pickle: only from a source you trust)")
    ap.add_argument("--fork", action="store_true",
                    help="with --resume: continue the model as a new run in a new directory (needed to continue it "
                         "on another --env, or from an earlier model of a run that went on)")
    # (the sweep's retries: continue from the last reported checkpoint, whatever the failed attempt left)
    ap.add_argument("--replace-later", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--scalar-envs", action="store_true", help="SB3 make_vec_env over the scalar env instead of the native vector env")
    ap.add_argument("--progress-every", type=cli.number_type(0), default=30.0, metavar="SECONDS",
                    help="when stdout is not a terminal: a progress line every this many seconds (0: none)")
    ap.add_argument("--threads", type=cli.integer_type(1), default=1,
                    help="torch threads (default 1: the networks are small; on 2 idle cores 2 threads save ~10 %%, "
                         "but while another process holds a core they stall: the default PPO run took 3.0 min "
                         "instead of 0.3)")
    cli.add_no_progress(ap)
    cli.add_trust_pickles(ap)
    cli.add_json(ap, help="also write the run's summary (summary.json) as strict JSON to PATH (-: stdout)")
    cli.add_set(ap, help="override a setting of the tuned configuration (repeatable), e.g. learning_rate=1e-3, "
                         "net_arch=128,128, env_kwargs='{\"perturbation\": 1.0}' (or ppo.learning_rate=1e-3, "
                         "as in the sweep); kept by --resume")
    cli.add_deprecated(ap, "--seed", "--seeds", "seeds", type=cli.integer_type(0, SEED_MAX), wrap=lambda s: [s])
    cli.add_deprecated(ap, "--eval-episodes", "--episodes", "episodes", type=cli.integer_type(1))
    return ap


def _checkpoint_hint(given):
    """``; it holds checkpoints: --resume <newest>`` when ``given`` names a run directory (or a
    pointer to one) without ``model.zip``, else ``""``."""
    p = Path(given)
    d = read_pointer(p) or (read_pointer(p / "latest") if p.is_dir() and (p / "latest").exists() else None) or p
    found = newest_checkpoint(d) if Path(d).is_dir() else None
    if found is None:
        return ""
    ck, steps = found
    return (f"; {d} holds checkpoints (the run ended before its final save): continue from the newest, "
            f"{steps:,} steps, with --resume {ck}")


def _unfinished_newer_runs(run_dir, env, algo):
    """Run directories of ``env``/``algo`` beside ``run_dir``, named later, that hold no
    ``model.zip`` but a checkpoint: ``[(dir, checkpoint, steps), ...]``."""
    out = []
    for d in sorted(Path(run_dir).parent.glob(f"{env}__{algo}__s*")):
        if d.name > Path(run_dir).name and RUN_NAME_RE.fullmatch(d.name) and not (d / "model.zip").exists():
            found = newest_checkpoint(d)
            if found is not None:
                out.append((d, *found))
    return out


def _newest_model_of(run_dir):
    """The saved model of ``run_dir`` with the most steps: ``model.zip`` when there is one (the
    run's own latest), else its newest checkpoint or ``best_model.zip``; ``(path, steps)`` or None."""
    run_dir = Path(run_dir)
    if (run_dir / "model.zip").is_file():
        return run_dir / "model.zip", saved_steps(run_dir / "model.zip")
    found = [f for f in [newest_checkpoint(run_dir)] if f is not None]
    if (run_dir / "best_model.zip").is_file():
        found.append((run_dir / "best_model.zip", saved_steps(run_dir / "best_model.zip") or 0))
    return max(found, key=lambda f: f[1] or 0) if found else None


def _check_output_locations(ap, args):
    """Every place the run writes, checked before any work (a refused run writes nothing there)."""
    if args.tensorboard:  # ("": <out>/tb, checked once --out is known)
        problem = cli.dir_write_problem(args.tensorboard)
        if problem:
            ap.error(f"--tensorboard {args.tensorboard}: {problem}")
    if args.json is not None and str(args.json) != "-":
        problem = cli.file_write_problem(args.json)
        if problem:
            ap.error(f"--json {args.json}: {problem}")


def _env_kwargs_problem(env_id, env_kwargs):
    """Why ``env_kwargs`` cannot build ``env_id`` (one env, built and reset), or None."""
    import gymnasium as gym

    try:
        env = gym.make(env_id, **env_kwargs)
        try:
            env.reset(seed=0)
        finally:
            env.close()
    except (ValueError, TypeError, gym.error.Error) as exc:
        # (gymnasium re-raises with the whole kwargs dict appended: the env's own message says it)
        return f"{type(exc).__name__}: {exc}".splitlines()[0].split(" was raised from the environment creator")[0]
    return None


def parse_args(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    args.explicit_out = args.out is not None
    args.notes = []  # printed when training starts

    args.source = None  # metadata of the resumed run (progress.json / summary.json), if any
    given = args.resume
    if args.fork and args.resume is None:
        ap.error("--fork continues a saved model as a new run: it needs --resume")
    if args.resume is not None:
        try:
            args.resume = resolve_model_path(args.resume)
        except FileNotFoundError as exc:
            ap.error(f"--resume: {exc}{_checkpoint_hint(given)}")
        try:
            vp = vecnormalize_path(args.resume)
            algo = detect_algo(args.resume)
        except (FileNotFoundError, ValueError) as exc:
            ap.error(f"--resume: {exc}")
        if not vp.is_file():
            ap.error(f"--resume: {args.resume} has no VecNormalize statistics: expected {vp} (the pairing rule: "
                     f"model.zip <-> vecnormalize.pkl, best_model.zip <-> best_vecnormalize.pkl, "
                     f"checkpoints/<algo>_<N>_steps.zip <-> checkpoints/<algo>_vecnormalize_<N>_steps.pkl)")
        if args.algo is not None and args.algo != algo:
            ap.error(f"--algo {args.algo}: {args.resume} is a {algo} model (a model continues with the algorithm "
                     f"that trained it)")
        if algo not in ALGOS:
            ap.error(f"--resume: {args.resume} is a {algo} model; train.py trains {', '.join(ALGOS)}")
        args.algo = algo
        args.source = run_metadata(args.resume)
        src_env = args.source.get("env_id")
        if args.env is not None and src_env and src_env in registry.ENV_IDS and registry.task(args.env[0]).id != src_env:
            if not args.fork:
                ap.error(f"--env {args.env[0]}: {args.resume} was trained on {registry.alias_of(src_env)}; resuming it "
                         f"on another task would overwrite and relabel that run: give --fork to continue the model as "
                         f"a new {args.env[0]} run in a new directory")
        if args.out is None and not args.fork:
            args.out = run_dir_of(args.resume)
    source = args.source or {}
    args.algo = args.algo or "ppo"
    args.seed = args.seeds[0] if args.seeds else int(source.get("seed", 0))
    args.seeds = [args.seed]
    if args.n_envs is None and source.get("n_envs"):
        args.n_envs = int(source["n_envs"])
    if args.env is not None:
        args.env = args.env[0]
    else:
        try:
            args.env = registry.task(source.get("env_id", "hawkmoth")).alias
        except ValueError as exc:
            ap.error(f"--resume: {exc}")
    args.env_id = registry.task(args.env).id
    try:
        sets = cli.parse_sets(args.set, algos=ALGOS)
    except ValueError as exc:
        ap.error(str(exc))
    args.untuned = bool(sets) or bool(source.get("overrides"))  # untuned defaults only with settings given
    try:
        tuned = config_for(args.algo, args.env_id, untuned=args.untuned)
    except ValueError as exc:
        ap.error(f"--env {args.env} --algo {args.algo}: {exc}")
    args.overrides = dict(source.get("overrides") or {})  # a resumed run keeps its overrides ...
    other = sorted(a for a in sets if a not in (None, args.algo))
    if other:
        ap.error(f"--set {other[0]}.{next(iter(sets[other[0]]))}=...: this run trains {args.algo}")
    args.overrides.update(sets.get(None, {}))  # ... unless the command line replaces them
    args.overrides.update(sets.get(args.algo, {}))
    try:
        cfg = with_overrides(tuned, args.overrides)
    except (ValueError, TypeError) as exc:
        ap.error(f"--set: {exc}")
    args.overrides = {k: v for k, v in config_dict(cfg).items() if k in args.overrides}  # typed, for the JSON
    if cfg.env_kwargs:  # one env built now: a bad key or value is a usage error, not a traceback later
        problem = _env_kwargs_problem(args.env_id, cfg.env_kwargs)
        if problem:
            ap.error(f"--set env_kwargs={_dumps(cfg.env_kwargs, indent=None)}: {problem}")

    args.given, args.target_hint = given, cfg.total_timesteps
    if args.tensorboard is None and source.get("tensorboard"):
        args.tensorboard = ""  # a resumed run keeps logging (into the same directory when it stays in place)
        if args.out is not None and run_dir_of(args.resume).resolve() == Path(args.out).resolve():
            args.tensorboard = source["tensorboard"]
    if args.tensorboard is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            ap.error("--tensorboard needs the tensorboard package: pip install -e '.[train]' (or pip install tensorboard)")
    _check_output_locations(ap, args)  # (<out>/tb once --out is known)

    args.pointer = None  # the runs/<env>__<algo>/latest this run moves once it has saved a model
    if args.out is None:  # a new, never-colliding run directory (a fork: beside the run it continues)
        root = RUNS
        if args.fork and RUN_NAME_RE.fullmatch(run_dir_of(args.resume).name):
            root = run_dir_of(args.resume).parent
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = root / f"{args.env}__{args.algo}__s{args.seed}__{stamp}"
        for k in range(1, 1000):
            args.out = base if k == 1 else base.with_name(f"{base.name}-{k}")
            try:
                args.out.mkdir(parents=True)
                break
            except FileExistsError:
                continue
            except OSError as exc:
                ap.error(f"cannot create the run directory {args.out}: {exc.strerror or exc}")
        args.pointer = latest_pointer(root, args.env, args.algo)
    else:
        if args.fork and run_dir_of(args.resume).resolve() == args.out.resolve():
            ap.error(f"--fork continues {args.resume.name} in a new run directory: --out {args.out} is the run it "
                     f"comes from (leave --out out for a new runs/... directory)")
        problem = cli.dir_write_problem(args.out)
        if problem:
            ap.error(f"--out {args.out} is not a writable directory: {problem}")
        if not args.explicit_out and (m := RUN_NAME_RE.fullmatch(args.out.name)) and m["algo"] == args.algo \
                and m["env"] == args.env:
            args.pointer = latest_pointer(args.out.parent, m["env"], args.algo)  # resuming a named run in place
    if args.tensorboard == "":
        args.tensorboard = args.out / "tb"
        _check_output_locations(ap, args)
    if args.tensorboard is not None:
        args.tensorboard = Path(args.tensorboard)
    args.same_dir = args.resume is not None and run_dir_of(args.resume).resolve() == args.out.resolve()
    return args


def _check_resume(args):
    """Refuse (:class:`RunError`) a resume that would train over a finished run without more
    steps asked, or overwrite a later model of the run it writes into; note what it continues."""
    if args.resume is None:
        return
    source, given = args.source or {}, args.given
    have = saved_steps(args.resume)
    target = args.timesteps or source.get("target_timesteps") or args.target_hint
    src_dir = run_dir_of(args.resume)
    summ = _read_summary(src_dir) if args.resume.name == "model.zip" else {}
    if have is not None and target <= have:
        what = f"at {have:,} steps"
        if summ.get("complete"):
            final = (summ.get("final") or {}).get("success_rate")
            what = (f"a finished run ({have:,} of {source.get('target_timesteps') or have:,} steps"
                    + (f", final success {final:.0%})" if final is not None else ")"))
        pointer = read_pointer(given) is not None
        msg = f"--resume {f'{given} -> {src_dir}' if pointer else given} is {what}; train it further with --timesteps above {have:,}"
        if pointer:
            msg += f" ({Path(given).name} points at the last {args.env}/{args.algo} run that saved a final model)"
        for d, ck, steps in _unfinished_newer_runs(src_dir, args.env, args.algo):
            msg += f"; the later run {d} saved no final model: continue it with --resume {ck} ({steps:,} steps)"
        raise RunError(msg)
    if summ.get("complete"):
        args.notes.append(f"continuing the finished run {src_dir} from {have:,} to {target:,} steps")
    if not args.same_dir or args.replace_later:
        return
    newest = _newest_model_of(args.out)
    if newest is not None and newest[0].resolve() != args.resume.resolve():
        npath, nsteps = newest
        if npath.name == "model.zip" or (nsteps or 0) > (have or 0):
            raise RunError(f"--resume {given}: {os.path.relpath(args.resume, args.out)} ({have or 0:,} steps) is an "
                           f"earlier model than {npath} ({nsteps or 0:,} steps), which continuing it in {args.out} "
                           f"would replace: give --fork to continue it in a new run directory (or --out DIR), or "
                           f"--resume {npath} to continue the later one")
    found = newest_checkpoint(args.out)
    if args.resume.name == "model.zip" and found and found[1] > (have or 0):
        args.notes.append(f"note: {found[0]} ({found[1]:,} steps) is later than model.zip ({have or 0:,}): the run "
                          f"went on after its last final save; --resume {found[0]} continues from there instead")


def _read_summary(run_dir):
    try:
        return json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


# ---------------------------------------------------------------------------------------------
# signals
# ---------------------------------------------------------------------------------------------
class Signals:
    """SIGINT/SIGTERM policy. ``mode``: "train" or "save" -> remember the request (training
    stops at the next step; a save finishes first); anything else (setup, evaluation) ->
    KeyboardInterrupt, since nothing is lost by abandoning it."""

    def __init__(self):
        self.requested = None  # the signal number once one arrived
        self.mode = "setup"
        self._old = {}

    def install(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            if s == signal.SIGINT and signal.getsignal(s) == signal.SIG_IGN:
                continue  # started with SIGINT ignored (a background job): keep it so, as Python does
            self._old[s] = signal.signal(s, self._handler)

    def restore(self):
        for s, h in self._old.items():
            signal.signal(s, h)

    def _handler(self, signum, frame):
        first = self.requested is None
        self.requested = self.requested or signum
        if self.mode in ("train", "save"):
            if first:
                os.write(2, b"\ninterrupt: stopping at the next step and saving the model ...\n")
            return
        raise KeyboardInterrupt


def _hms(s):
    s = int(s)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------
def main(argv=None, *, on_event=None, handle_signals=True):
    """Run ``train.py`` with the command line ``argv`` (default ``sys.argv[1:]``) and return its
    exit status (0 done, 1 failed — a save that could not be written, or training that died —, 2
    refused, 3 ``--out`` locked, 128 + signal when interrupted).

    For callers that drive training (``controllers.sweep``): ``on_event(event, data)`` is called
    with ``"progress"`` after each periodic evaluation or checkpoint (``data``: ``timesteps``,
    ``evaluation`` — the :func:`~controllers.evaluate.evaluate_controller` result, or None — and
    ``checkpoint`` — the checkpoint's model path, or None) and with ``"end"`` and the summary
    once ``summary.json`` is final. An exception it raises ends the run like any error (nothing
    more is saved). ``handle_signals=False`` leaves SIGINT/SIGTERM to the caller (a Ray worker).
    """
    sig = Signals()
    if handle_signals:
        sig.install()
    held = []  # the lock's file descriptor, closed (released) when the run ends
    try:
        args = parse_args(argv)
        return _run(args, sig, held, on_event or (lambda event, data: None))
    except RunError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_LOCKED if isinstance(exc, RunLocked) else cli.EXIT_USAGE
    except KeyboardInterrupt:
        print("\ninterrupted before training started: nothing saved", file=sys.stderr)
        return 128 + (sig.requested or signal.SIGINT)
    finally:
        for fd in held:
            os.close(fd)
        sig.restore()


def _run(args, sig, held, on_event):
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)
    _check_resume(args)
    out, algo = args.out, args.algo
    off_policy = algo in ("sac", "td3")

    # -- 1. the run directory: ours alone, and empty unless we continue the run in it ------------
    held.append(acquire_lock(out))
    existing = existing_run_files(out)
    if existing and not args.same_dir:
        if not args.overwrite:
            raise RunError(f"{out} already holds a run ({', '.join(existing[:4])}{', ...' if len(existing) > 4 else ''}): "
                           f"continue it with --resume {out}, replace it with --overwrite, or choose another --out")
        for f in existing:
            (out / f).unlink()

    # -- 2. settings: the tuned config, overridden by the command line / the resumed run ---------
    cfg = with_overrides(config_for(algo, args.env_id, untuned=args.untuned), args.overrides)
    n_envs = args.n_envs or cfg.n_envs
    eval_freq = cfg.eval_freq if args.eval_freq is None else args.eval_freq
    ckpt_freq = cfg.checkpoint_freq if args.checkpoint_freq is None else args.checkpoint_freq
    source = args.source or {}
    prev = run_metadata(out / "model.zip") if args.same_dir else {}  # progress.json, else summary.json
    history = list(prev.get("history", []))
    best = prev.get("best")
    if best is None and (out / "best_model.zip").exists():  # a summary without "best": the first maximum
        periodic = [h for h in history if h.get("tag") == "periodic" and h.get("success_rate") is not None]
        if periodic:
            top = max(periodic, key=lambda h: h["success_rate"])
            best = {k: top.get(k) for k in ("timesteps", "success_rate", "mean_time_in_envelope_s")}
    checkpoints = list(prev.get("checkpoints", []))
    # training time and segments of the run so far (a resumed run reports its total)
    before_s = float(source.get("train_seconds_total") or source.get("train_seconds") or 0) if args.resume else 0.0
    segments = int(source.get("segments") or 1) + 1 if args.resume is not None else 1

    # -- 3. environment and model (fresh, or the saved pair continued) ---------------------------
    # VecNormalize: observations always; rewards for PPO only (off-policy keeps raw rewards)
    env = make_training_env(args.env_id, n_envs, args.seed, native=not args.scalar_envs, env_kwargs=cfg.env_kwargs,
                            norm_reward=not off_policy, gamma=cfg.gamma)
    tb = None if args.tensorboard is None else str(args.tensorboard)
    resumed = None
    if args.resume is not None:
        try:
            model, vn, resumed = load_pair(args.resume, env=env, algo=algo, tensorboard_log=tb,
                                           replay_buffer=off_policy, trust_pickles=args.trust_pickles)
        except (FileNotFoundError, ValueError) as exc:
            raise RunError(f"--resume: {exc}") from None
        if tuple(vn.observation_space.shape) != tuple(env.observation_space.shape):
            raise RunError(f"--resume: {resumed['vecnormalize']} has observation shape {vn.observation_space.shape}, "
                           f"{args.env_id} has {env.observation_space.shape}")
        vn.set_venv(env.venv)
        vn.training = True
        env = vn
        model.set_env(env)
        if off_policy:
            if resumed["replay_buffer"] is not None and model.replay_buffer.n_envs != n_envs:
                raise RunError(f"--resume: the replay buffer of {args.resume} was filled by {model.replay_buffer.n_envs} "
                               f"envs, not {n_envs}: resume with --n-envs {model.replay_buffer.n_envs}")
            if resumed["replay_buffer"] is None:  # refill before the updates resume
                model.learning_starts = int(model.num_timesteps) + cfg.learning_starts
                print(f"(no replay buffer saved with {args.resume.name}: collecting {cfg.learning_starts} steps "
                      f"before updating)", flush=True)
        resumed["timesteps"] = int(model.num_timesteps)
        resumed["policy_sha256"] = policy_digest(model)
        history.append({"tag": "resumed", "timesteps": int(model.num_timesteps), "from": resumed["model"]})
    else:
        model = make_model(algo, env, cfg, seed=args.seed, tensorboard_log=tb)
    sig.mode = "train"  # from here a signal stops the run at the next step, with everything saved
    start = int(model.num_timesteps)
    target = args.timesteps or (source.get("target_timesteps") if args.resume is not None else None) or cfg.total_timesteps
    if target <= start:
        raise RunError(f"{args.resume} already has {start} steps; pass --timesteps above {start} to train further")

    # -- 4. saving: each save one transaction (all its files or none), never split by a signal ---
    clock = {"t0": None}  # when this segment's training started

    def write(path, data):
        commit([(path, data)])

    def commit(files):
        mode, sig.mode = sig.mode, "save"
        try:
            write_files(files)
        except OSError as exc:
            raise SaveFailed(files, exc) from None
        finally:
            sig.mode = mode

    def file_digests(staged=()):
        new = {Path(p).resolve(): sha256(b) for p, b in staged}
        return {f: new.get((out / f).resolve()) or sha256((out / f).read_bytes())
                for f in RUN_FILES[:5] if (out / f).resolve() in new or (out / f).exists()}

    def state(**extra):
        spent = before_s + (time.perf_counter() - clock["t0"] if clock["t0"] is not None else 0.0)
        return {"algo": algo, "env_id": args.env_id, "seed": args.seed, "n_envs": n_envs, "target_timesteps": target,
                "timesteps": int(model.num_timesteps), "history": history, "best": best,
                "checkpoints": checkpoints, "resumed_from": resumed, "run_dir": str(out), "overrides": args.overrides,
                "tensorboard": tb, "segments": segments, "train_seconds_total": spent, **extra}

    def save_progress(**extra):
        write(out / "progress.json", dumps(state(**extra)))

    def save_model(path, extra=(), new_best=None):
        # the replay buffer only with model.zip: it is large, and what --resume of the run needs
        files, _, _ = pair_files(model, env, path, replay_buffer=off_policy and path.name == "model.zip")
        extra = list(extra)
        summ = _read_summary(out) if new_best is not None else {}
        if summ.get("files"):  # a resumed run's summary goes on describing the best pair on disk
            summ["files"].update({f: d for f, d in file_digests(files).items() if f.startswith("best_")})
            summ["best"] = new_best
            extra.append((out / "summary.json", dumps(summ)))
        commit(files + extra)
        return files

    def evaluate_now(tag):
        vn = pickle.loads(pickle.dumps(env))  # frozen copy of the normalisation statistics
        vn.training, vn.norm_reward = False, False
        mode, sig.mode = sig.mode, "eval"
        try:
            res = evaluate_controller(SB3Policy(model, vn), args.env_id, args.episodes, seed=10_000 + args.seed,
                                      env_kwargs=cfg.env_kwargs)
        finally:
            sig.mode = mode
        res["timesteps"] = int(model.num_timesteps)
        res["tag"] = tag
        return res

    def next_multiple(n, freq):
        return (n // freq + 1) * freq if freq else None

    # -- 5. the callback: stop on a signal, progress, periodic evaluations and checkpoints --------
    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None
            self.next_eval = next_multiple(start, eval_freq)
            self.next_ckpt = next_multiple(start, ckpt_freq)
            self.lines = False  # one-line progress (set when there is no bar)
            self.t0 = self.t_line = time.perf_counter()
            self.last_eval = None

        def say(self, msg):
            (self.bar.write if self.bar is not None else print)(msg)
            sys.stdout.flush()

        def _on_training_start(self):
            if not args.no_progress and sys.stdout.isatty():
                from tqdm.auto import tqdm

                self.bar = tqdm(total=target, initial=start, desc=f"{algo.upper()} {args.env}", unit="step",
                                disable=None)  # (disabled when stderr is not a terminal)
                if self.bar.disable:
                    self.bar = None
            self.lines = self.bar is None and not args.no_progress and args.progress_every > 0
            for note in args.notes:
                print(note, flush=True)
            print(f"training {args.env_id}: {algo.upper()}, steps {start} -> {target}, {n_envs} envs, seed {args.seed}, "
                  f"run directory {out} (Ctrl-C saves and stops)", flush=True)
            self.t0 = self.t_line = time.perf_counter()

        def progress_line(self, n):
            el = time.perf_counter() - self.t0
            ev = (f"success {self.last_eval['success_rate']:.0%} at {self.last_eval['timesteps']:,} steps"
                  if self.last_eval else "no evaluation yet")
            self.say(f"[{n:,}/{target:,} steps {n / target:.0%}] {(n - start) / max(el, 1e-9):,.0f} steps/s, "
                     f"elapsed {_hms(el)}, {ev}")

        def _on_step(self):
            nonlocal best
            if sig.requested:
                return False
            n = self.num_timesteps
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            elif self.lines and time.perf_counter() - self.t_line >= args.progress_every:
                self.t_line = time.perf_counter()
                self.progress_line(n)
            res = ckpt = None
            if self.next_eval is not None and n >= self.next_eval:
                self.next_eval = next_multiple(n, eval_freq)
                res = self.last_eval = evaluate_now("periodic")
                history.append(res)
                _log_evaluation(self.logger, res, n)
                improved = best is None or res["success_rate"] > best["success_rate"]
                self.say(f"[{n}] success {res['success_rate']:.0%}, time in envelope {res['mean_time_in_envelope_s']:.2f} s, "
                         f"cost {res['mean_cost']:.3g}" + (" (new best)" if improved else ""))
                if improved:
                    new_best = {"timesteps": n, "success_rate": res["success_rate"],
                                "mean_time_in_envelope_s": res["mean_time_in_envelope_s"]}
                    save_model(out / "best_model.zip", new_best=new_best)
                    best = new_best
                save_progress()
            if self.next_ckpt is not None and n >= self.next_ckpt:
                self.next_ckpt = next_multiple(n, ckpt_freq)
                ckpt = out / "checkpoints" / f"{algo}_{n}_steps.zip"
                try:
                    ckpt.parent.mkdir(exist_ok=True)
                except OSError as exc:
                    raise SaveFailed([(ckpt, b"")], exc) from None
                save_model(ckpt)
                checkpoints.append(n)
                save_progress()
                self.say(f"[{n}] checkpoint checkpoints/{algo}_{n}_steps.zip")
            if res is not None or ckpt is not None:
                try:
                    on_event("progress", {"timesteps": n, "evaluation": res, "checkpoint": ckpt})
                except Exception as exc:  # the caller's own: it ends the run, nothing more saved
                    raise _FromCaller(exc) from exc
            return not sig.requested

        def close(self):
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    # -- 6. train ---------------------------------------------------------------------------------
    # (summary.json stays: it describes model.zip, which a new one replaces together with it)
    save_progress()
    cb = Progress()
    interrupted = failure = None
    clock["t0"] = t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=target - start, callback=cb, reset_num_timesteps=args.resume is None,
                    tb_log_name=algo)
    except KeyboardInterrupt:  # during a periodic evaluation
        interrupted = "periodic evaluation"
    except _FromCaller as exc:
        env.close()
        raise exc.error from None
    except SaveFailed as exc:  # a checkpoint or best model that could not be written
        failure = exc
    except Exception as exc:  # noqa: BLE001  (training died: NaN in the policy, an error in an env, ...)
        failure = exc
    finally:
        cb.close()
        sig.mode = "save"
    train_s = time.perf_counter() - t0
    if sig.requested and interrupted is None:
        interrupted = "training"
    if failure is not None:
        return _failed(failure, args, model, env, state, commit, save_model, file_digests, out, cfg)

    # -- 7. save (model, statistics and summary in one transaction), then the final evaluation ----
    summary = state(train_seconds=train_s, config=config_dict(cfg))
    summary.update(status="interrupted" if interrupted else "saved", complete=False,
                   interrupted=interrupted is not None, interrupted_during=interrupted, final=None,
                   policy_sha256=policy_digest(model))
    try:
        files, _, _ = pair_files(model, env, out / "model.zip", replay_buffer=off_policy)
        summary["files"] = file_digests(files)
        commit(files + [(out / "summary.json", dumps(summary))])  # consistent with model.zip from here on
    except SaveFailed as exc:
        return _failed(exc, args, model, env, state, commit, None, file_digests, out, cfg)
    if args.pointer is not None:
        try:
            point_latest(args.pointer, out)
        except OSError as exc:
            print(f"{PROG}: warning: could not point {args.pointer} at {out}: {exc.strerror or exc}", file=sys.stderr)
    final = None
    if interrupted is None:
        sig.mode = "eval"  # a signal from here abandons the evaluation (KeyboardInterrupt)
        try:
            if sig.requested:
                raise KeyboardInterrupt
            print(f"final evaluation over {args.episodes} seeded episodes ...", flush=True)
            final = evaluate_now("final")
        except KeyboardInterrupt:
            final, interrupted = None, "final evaluation"
        sig.mode = "save"
    if final is not None:
        if tb is not None and not any(h.get("tag") == "periodic" and h.get("timesteps") == final["timesteps"]
                                      for h in history):  # (a periodic one at this step is the same evaluation)
            _log_evaluation(model.logger, final, final["timesteps"])
        history.append(final)
        summary.update(history=history, status="complete", complete=True, final=final)
    if interrupted is not None:
        summary.update(status="interrupted", interrupted=True, interrupted_during=interrupted)
    try:
        if final is not None or interrupted is not None:
            write(out / "summary.json", dumps(summary))
            save_progress()
        if args.json is not None:
            cli.write_json(args.json, summary)
    except (SaveFailed, OSError) as exc:  # model.zip and its summary are saved: only this report is lost
        what = exc.path if isinstance(exc, SaveFailed) else args.json
        print(f"{PROG}: error: cannot write {what}: {_why(exc)}; {out / 'model.zip'} and its statistics are saved",
              file=sys.stderr)
        return cli.EXIT_FAILED
    finally:
        env.close()
        model.logger.close()
    if interrupted is not None:
        signum = sig.requested or signal.SIGINT
        print(f"\ninterrupted during {interrupted} at {model.num_timesteps} steps; saved {out / 'model.zip'}, "
              f"{out / 'vecnormalize.pkl'} and {out / 'summary.json'} (\"interrupted\": true)")
        if interrupted == "final evaluation":
            print(f"training had finished: evaluate the saved policy with python -m controllers.evaluate --agent {out}, "
                  f"or train further with: python train.py --resume {out} --timesteps <more than {model.num_timesteps}>",
                  flush=True)
        else:
            print(f"resume with: python train.py --resume {out} --timesteps {target}", flush=True)
        return 128 + int(signum)
    fin = summary["final"]
    lo, hi = fin.get("success_rate_ci95") or (math.nan, math.nan)
    total = summary["train_seconds_total"]
    took = f"{train_s / 60:.1f} min" if segments == 1 else \
        f"{total / 60:.1f} min over {segments} segments (this one {train_s / 60:.1f} min)"
    print(f"\n{args.env_id}, {algo.upper()}: {model.num_timesteps} steps in {took}; final evaluation over "
          f"{args.episodes} seeded episodes: success {fin['success_rate']:.0%} (95 % CI {lo:.0%}-{hi:.0%}), mean "
          f"time in envelope {fin['mean_time_in_envelope_s']:.2f} of {fin['episode_s']:.2f} s, mean cost "
          f"{fin['mean_cost']:.2f}, effort {fin['mean_effort']:.3f}")
    print(f"saved {out / 'model.zip'} and {out / 'vecnormalize.pkl'}"
          + (f"; {args.pointer} -> {out.name}" if args.pointer is not None else ""))
    on_event("end", summary)
    return 0


def _log_evaluation(logger, res, step):
    """The ``eval/*`` scalars of one evaluation, written at ``step`` (TensorBoard and SB3's other
    outputs)."""
    for k in ("success_rate", "mean_time_in_envelope_s", "mean_cost", "mean_effort"):
        logger.record(f"eval/{k.replace('mean_time', 'time')}", res[k])
    logger.dump(step)  # as SB3's EvalCallback: at this step


class _FromCaller(Exception):
    """An exception raised by the caller's ``on_event``, carried out of SB3's loop unchanged."""

    def __init__(self, error):
        self.error = error
        super().__init__(str(error))


class SaveFailed(Exception):
    """A save (one transaction of files) that could not be written; nothing of it landed."""

    def __init__(self, files, exc):
        target = getattr(exc, "target", None) or (files[-1][0] if files else None)
        self.path = Path(target) if target is not None else None
        self.exc = exc
        super().__init__(f"cannot write {self.path}: {_why(exc)}")


def _why(exc):
    exc = getattr(exc, "exc", exc)
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def _finite_policy(model):
    import torch

    return all(bool(torch.isfinite(v).all()) for v in model.policy.state_dict().values() if v.is_floating_point())


def _failed(exc, args, model, env, state, commit, save_model, file_digests, out, cfg):
    """A run that died: keep what can be kept, say what happened, exit :data:`controllers.cli.EXIT_FAILED`.

    A failed save changed nothing on disk (the previous files stand); the failure is noted in
    ``progress.json`` if that small file can still be written. A training error with finite
    policy parameters saves the model as usual (``summary.json`` ``"status": "failed"``); with
    non-finite ones (diverged) nothing replaces the previous model: the summary of a fresh run
    (or ``progress.json`` of a resumed one) records the failure and the newest checkpoint."""
    n = int(model.num_timesteps)
    saved = None
    if isinstance(exc, SaveFailed):
        reason = f"{exc}; nothing of that save was written (the files saved before it are intact)"
    else:
        diverged = not _finite_policy(model)
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        reason = (f"the policy parameters became non-finite (NaN/inf): training diverged; lower learning_rate, "
                  f"log_std_init or the other settings given with --set ({type(exc).__name__}: {first})"
                  if diverged else f"{type(exc).__name__}: {first}")
        if not diverged and save_model is not None:
            summary = state(config=config_dict(cfg))
            summary.update(status="failed", error=reason, complete=False, interrupted=False, final=None,
                           policy_sha256=policy_digest(model))
            try:
                files, _, _ = pair_files(model, env, out / "model.zip", replay_buffer=args.algo in ("sac", "td3"))
                summary["files"] = file_digests(files)
                commit(files + [(out / "summary.json", dumps(summary))])
                saved = f"saved the model at {n:,} steps: {out / 'model.zip'} (summary.json: \"status\": \"failed\")"
            except SaveFailed as exc2:
                reason += f"; saving the model failed too ({exc2})"
    record = dict(status="failed", error=reason, failed_at_timesteps=n)
    if saved is None:
        try:  # (the record of the failure; on a full disk this small file may still fit)
            commit([(out / "progress.json", dumps(state(**record)))])
            if not args.same_dir and not (out / "model.zip").exists():  # a fresh run: its summary is the failure
                summary = state(config=config_dict(cfg), **record)
                summary.update(complete=False, interrupted=False, final=None, policy_sha256=None, timesteps=None,
                               files=file_digests())
                commit([(out / "summary.json", dumps(summary))])
        except SaveFailed:
            pass
        found = newest_checkpoint(out)
        if (out / "model.zip").exists():
            saved = (f"{out / 'model.zip'} is the model saved before ({saved_steps(out / 'model.zip') or 0:,} steps), "
                     f"unchanged")
        elif found is not None:
            saved = f"the newest checkpoint is {found[0]} ({found[1]:,} steps)"
        else:
            saved = "no model was saved"
    env.close()
    model.logger.close()
    print(f"{PROG}: error: training failed at {n:,} steps: {reason}\n{PROG}: {saved}", file=sys.stderr)
    return cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(cli.run(main, prog=PROG))
