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
    python train.py --algo sac                        # SAC, hawkmoth (the native vector env, 4 members)
    python train.py --algo td3 --env bird --seeds 1
    python train.py --resume runs/hawkmoth__ppo/latest            # continue an interrupted run to its target
    python train.py --resume runs/hawkmoth__ppo/latest/checkpoints/ppo_200000_steps.zip --timesteps 400000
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
    summary.json                           written last: final evaluation, history, config,
                                           SHA-256 of the files; "complete" / "interrupted"
    tb/                                    with --tensorboard: SB3's and the project's metrics
    .lock                                  held (flock) by the live run, holds its pid

Guarantees: a directory is written by one live run at a time (a second run on it refuses);
every file is written atomically (temporary file + rename); each model file is paired with its
statistics by name (:func:`controllers.agents.storage.vecnormalize_path`) and by the model's SHA-256 recorded in
the statistics (and in the replay buffer); a fresh run refuses a directory that already holds a
run unless ``--overwrite``; Ctrl-C (SIGINT, or SIGTERM) stops training at the next environment
step, saves the model, its statistics (and replay buffer) and a summary marked
``"interrupted": true``, prints the command to resume and exits with 130 (143 for SIGTERM);
Ctrl-C during an evaluation abandons that evaluation. A run refused because another live run
holds ``--out`` exits with 3, other refusals with 2 (the exit codes of :mod:`controllers.cli`).
``--json PATH`` also writes the summary there. JSON files are strict: an undefined value
(e.g. ``mean_final_deviation`` when every evaluation episode terminated) is ``null``, never
``NaN``.

``--resume`` takes a run directory or pointer (its ``model.zip``), ``model.zip``,
``best_model.zip`` or a checkpoint, and always loads the statistics paired with that file (or
refuses); SAC/TD3 resumed from ``model.zip`` continue with its replay buffer, from any other
file with an empty one (refilled for ``learning_starts`` steps before the updates resume).
Resuming into the run's own directory (the default ``--out`` then) keeps its evaluation history
and its best model (replaced only by a strictly better evaluation), and evaluates / checkpoints at
the next multiple of the frequencies, never several times back to back.

Progress: on a terminal a progress bar; when stdout is not a terminal (CI logs, ``nohup``) one
line every ``--progress-every`` seconds (steps, steps/s, elapsed time, success of the last
periodic evaluation). With ``--tensorboard``, the periodic evaluations (``eval/success_rate``,
``eval/time_in_envelope_s``, ``eval/mean_cost``, ``eval/mean_effort``) are logged next to SB3's
own scalars (``rollout/success_rate`` is the training episodes' ``info["is_success"]``).
"""

from __future__ import annotations

import math
import os
import pickle
import signal
import sys
import time
from pathlib import Path

import flapenv.registry as registry
from flapenv.jsonio import dumps as _dumps

from controllers import cli
from controllers.benchmark.episodes import evaluate_controller

from .builders import make_model, make_training_env
from .configs import ALGOS, config_dict, config_for, with_overrides
from .policy import SB3Policy
from .storage import (RUN_FILES, RUN_NAME_RE, RUNS, RunError, RunLocked, acquire_lock, detect_algo,  # noqa: F401
                      existing_run_files, latest_pointer, load_pair, point_latest, policy_digest, resolve_model_path,
                      run_dir_of, run_metadata, save_pair, sha256, vecnormalize_path, write_atomic)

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
                    help="run directory, latest pointer, model.zip, best_model.zip or checkpoint .zip to continue from")
    ap.add_argument("--scalar-envs", action="store_true", help="SB3 make_vec_env over the scalar env instead of the native vector env")
    ap.add_argument("--progress-every", type=cli.number_type(0), default=30.0, metavar="SECONDS",
                    help="when stdout is not a terminal: a progress line every this many seconds (0: none)")
    ap.add_argument("--threads", type=cli.integer_type(1), default=1,
                    help="torch threads (default 1: the networks are small; on 2 idle cores 2 threads save ~10 %%, "
                         "but while another process holds a core they stall: the default PPO run took 3.0 min "
                         "instead of 0.3)")
    cli.add_no_progress(ap)
    cli.add_json(ap, help="also write the run's summary (summary.json) as strict JSON to PATH (-: stdout)")
    cli.add_set(ap, help="override a setting of the tuned configuration (repeatable), e.g. learning_rate=1e-3, "
                         "net_arch=128,128, env_kwargs='{\"perturbation\": 1.0}' (or ppo.learning_rate=1e-3, "
                         "as in the sweep); kept by --resume")
    cli.add_deprecated(ap, "--seed", "--seeds", "seeds", type=cli.integer_type(0, SEED_MAX), wrap=lambda s: [s])
    cli.add_deprecated(ap, "--eval-episodes", "--episodes", "episodes", type=cli.integer_type(1))
    return ap


def parse_args(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    args.explicit_out = args.out is not None

    args.source = None  # metadata of the resumed run (progress.json / summary.json), if any
    if args.resume is not None:
        try:
            args.resume = resolve_model_path(args.resume)
            vp = vecnormalize_path(args.resume)
            algo = detect_algo(args.resume)
        except (FileNotFoundError, ValueError) as exc:
            ap.error(f"--resume: {exc}")
        if not vp.is_file():
            ap.error(f"--resume: {args.resume} has no VecNormalize statistics: expected {vp} (the pairing rule: "
                     f"model.zip <-> vecnormalize.pkl, best_model.zip <-> best_vecnormalize.pkl, "
                     f"checkpoints/<algo>_<N>_steps.zip <-> checkpoints/<algo>_vecnormalize_<N>_steps.pkl)")
        if args.algo is not None and args.algo != algo:
            ap.error(f"--algo {args.algo}: {args.resume} is a {algo} model")
        if algo not in ALGOS:
            ap.error(f"--resume: {args.resume} is a {algo} model; train.py trains {', '.join(ALGOS)}")
        args.algo = algo
        src = run_dir_of(args.resume)
        args.source = run_metadata(args.resume)
        if args.out is None:
            args.out = src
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
        config_for(args.algo, args.env_id)
    except ValueError as exc:
        ap.error(f"--env {args.env}: {exc}")
    args.overrides = dict(source.get("overrides") or {})  # a resumed run keeps its overrides ...
    try:
        sets = cli.parse_sets(args.set, algos=ALGOS)
    except ValueError as exc:
        ap.error(str(exc))
    other = sorted(a for a in sets if a not in (None, args.algo))
    if other:
        ap.error(f"--set {other[0]}.{next(iter(sets[other[0]]))}=...: this run trains {args.algo}")
    args.overrides.update(sets.get(None, {}))  # ... unless the command line replaces them
    args.overrides.update(sets.get(args.algo, {}))
    try:
        cfg = with_overrides(config_for(args.algo, args.env_id), args.overrides)
    except (ValueError, TypeError) as exc:
        ap.error(f"--set: {exc}")
    args.overrides = {k: v for k, v in config_dict(cfg).items() if k in args.overrides}  # typed, for the JSON
    if args.tensorboard is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            ap.error("--tensorboard needs the tensorboard package: pip install -e '.[train]' (or pip install tensorboard)")

    args.pointer = None  # the runs/<env>__<algo>/latest this run moves once it has saved a model
    if args.out is None:  # a new, never-colliding run directory
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = RUNS / f"{args.env}__{args.algo}__s{args.seed}__{stamp}"
        for k in range(1, 1000):
            args.out = base if k == 1 else base.with_name(f"{base.name}-{k}")
            try:
                args.out.mkdir(parents=True)
                break
            except FileExistsError:
                continue
            except OSError as exc:
                ap.error(f"cannot create the run directory {args.out}: {exc.strerror or exc}")
        args.pointer = latest_pointer(RUNS, args.env, args.algo)
    else:
        try:  # writable? (create it, and a file in it)
            args.out.mkdir(parents=True, exist_ok=True)
            probe = args.out / f".write-test.{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            ap.error(f"--out {args.out} is not a writable directory: {exc.strerror or exc}")
        if not args.explicit_out and (m := RUN_NAME_RE.fullmatch(args.out.name)) and m["algo"] == args.algo:
            args.pointer = latest_pointer(args.out.parent, m["env"], args.algo)  # resuming a named run in place
    args.same_dir = args.resume is not None and run_dir_of(args.resume).resolve() == args.out.resolve()
    return args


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
    exit status (0 done, 2 refused, 3 ``--out`` locked, 128 + signal when interrupted).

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
    cfg = with_overrides(config_for(algo, args.env_id), args.overrides)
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

    # -- 3. environment and model (fresh, or the saved pair continued) ---------------------------
    # VecNormalize: observations always; rewards for PPO only (off-policy keeps raw rewards)
    env = make_training_env(args.env_id, n_envs, args.seed, native=not args.scalar_envs, env_kwargs=cfg.env_kwargs,
                            norm_reward=not off_policy, gamma=cfg.gamma)
    tb = None if args.tensorboard is None else str(Path(args.tensorboard) if args.tensorboard else out / "tb")
    resumed = None
    if args.resume is not None:
        try:
            model, vn, resumed = load_pair(args.resume, env=env, algo=algo, tensorboard_log=tb,
                                           replay_buffer=off_policy)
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

    # -- 4. saving: every file atomic, never split by a signal -----------------------------------
    def write(path, data):
        mode, sig.mode = sig.mode, "save"
        try:
            write_atomic(path, data)
        finally:
            sig.mode = mode

    def file_digests():
        return {f: sha256((out / f).read_bytes()) for f in RUN_FILES[:5] if (out / f).exists()}

    def state(**extra):
        return {"algo": algo, "env_id": args.env_id, "seed": args.seed, "n_envs": n_envs, "target_timesteps": target,
                "timesteps": int(model.num_timesteps), "history": history, "best": best,
                "checkpoints": checkpoints, "resumed_from": resumed, "run_dir": str(out), "overrides": args.overrides,
                **extra}

    def save_progress():
        write(out / "progress.json", dumps(state()))

    def save_model(path):
        mode, sig.mode = sig.mode, "save"
        try:  # the replay buffer only with model.zip: it is large, and what --resume of the run needs
            save_pair(model, env, path, write=write, replay_buffer=off_policy and path.name == "model.zip")
        finally:
            sig.mode = mode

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
                for k in ("success_rate", "mean_time_in_envelope_s", "mean_cost", "mean_effort"):
                    self.logger.record(f"eval/{k.replace('mean_time', 'time')}", res[k])
                self.logger.dump(n)  # as SB3's EvalCallback: at this step
                improved = best is None or res["success_rate"] > best["success_rate"]
                self.say(f"[{n}] success {res['success_rate']:.0%}, time in envelope {res['mean_time_in_envelope_s']:.2f} s, "
                         f"cost {res['mean_cost']:.3g}" + (" (new best)" if improved else ""))
                if improved:
                    save_model(out / "best_model.zip")
                    best = {"timesteps": n, "success_rate": res["success_rate"],
                            "mean_time_in_envelope_s": res["mean_time_in_envelope_s"]}
                save_progress()
            if self.next_ckpt is not None and n >= self.next_ckpt:
                self.next_ckpt = next_multiple(n, ckpt_freq)
                (out / "checkpoints").mkdir(exist_ok=True)
                ckpt = out / "checkpoints" / f"{algo}_{n}_steps.zip"
                save_model(ckpt)
                checkpoints.append(n)
                save_progress()
                self.say(f"[{n}] checkpoint checkpoints/{algo}_{n}_steps.zip")
            if res is not None or ckpt is not None:
                on_event("progress", {"timesteps": n, "evaluation": res, "checkpoint": ckpt})
            return not sig.requested

        def close(self):
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    # -- 6. train ---------------------------------------------------------------------------------
    save_progress()
    if args.same_dir and (out / "summary.json").exists():
        # the summary describes the model about to be superseded: its content lives on in progress.json
        (out / "summary.json").unlink()
    cb = Progress()
    interrupted = None
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=target - start, callback=cb, reset_num_timesteps=args.resume is None,
                    tb_log_name=algo)
    except KeyboardInterrupt:  # during a periodic evaluation
        interrupted = "periodic evaluation"
    finally:
        cb.close()
        sig.mode = "save"
    train_s = time.perf_counter() - t0
    if sig.requested and interrupted is None:
        interrupted = "training"

    # -- 7. save, then the final evaluation --------------------------------------------------------
    save_model(out / "model.zip")
    summary = state(train_seconds=train_s, config=config_dict(cfg))
    summary.update(complete=False, interrupted=interrupted is not None, interrupted_during=interrupted,
                   final=None, policy_sha256=policy_digest(model), files=file_digests())
    write(out / "summary.json", dumps(summary))  # consistent with model.zip from here on
    if args.pointer is not None:
        point_latest(args.pointer, out)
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
        history.append(final)
        summary.update(history=history, complete=True, final=final)
        write(out / "summary.json", dumps(summary))
        save_progress()
    env.close()
    if args.json is not None:
        cli.write_json(args.json, summary)
    if interrupted is not None:
        summary.update(interrupted=True, interrupted_during=interrupted)
        write(out / "summary.json", dumps(summary))
        save_progress()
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
    print(f"\n{args.env_id}, {algo.upper()}: {model.num_timesteps} steps in {train_s / 60:.1f} min; final evaluation over "
          f"{args.episodes} seeded episodes: success {fin['success_rate']:.0%} (95 % CI {lo:.0%}-{hi:.0%}), mean "
          f"time in envelope {fin['mean_time_in_envelope_s']:.2f} of {fin['episode_s']:.2f} s, mean cost "
          f"{fin['mean_cost']:.2f}, effort {fin['mean_effort']:.3f}")
    print(f"saved {out / 'model.zip'} and {out / 'vecnormalize.pkl'}"
          + (f"; {args.pointer} -> {out.name}" if args.pointer is not None else ""))
    on_event("end", summary)
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main, prog=PROG))
