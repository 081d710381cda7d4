#!/usr/bin/env python
"""Train a PPO policy on a flapenv environment (the project's main job).

``python train.py`` with no arguments trains on the hawkmoth hover (``flapenv/HawkmothHover-v0``)
on the native batched vector environment, evaluates periodically on 100 seeded episodes, keeps
checkpoints, and finally saves the policy and its normalisation statistics to ``runs/<env>``
with a ``summary.json`` of the final evaluation.

Examples::

    python train.py                                   # hawkmoth, defaults of controllers.ppo
    python train.py --env bird --timesteps 300000
    python train.py --resume runs/hawkmoth            # continue an interrupted run to its target
    python train.py --resume runs/hawkmoth/checkpoints/ppo_200000_steps.zip --timesteps 400000

The run directory (``--out``)::

    model.zip, vecnormalize.pkl            the policy and its VecNormalize statistics (a pair)
    best_model.zip, best_vecnormalize.pkl  best periodic evaluation (strictly higher success rate)
    checkpoints/ppo_<N>_steps.zip, checkpoints/ppo_vecnormalize_<N>_steps.pkl
    progress.json                          run settings and the evaluation history, kept current
    summary.json                           written last: final evaluation, history, config,
                                           SHA-256 of the files; "complete" / "interrupted"
    .lock                                  held (flock) by the live run, holds its pid

Guarantees: a directory is written by one live run at a time (a second run on it refuses);
every file is written atomically (temporary file + rename); each model file is paired with its
statistics by name (``controllers.ppo.vecnormalize_path``) and by the model's SHA-256 recorded in
the statistics; a fresh run refuses a directory that already holds a run unless ``--overwrite``;
Ctrl-C (SIGINT, or SIGTERM) stops training at the next environment step, saves the model, its
statistics and a summary marked ``"interrupted": true``, prints the command to resume and exits
with 130 (143 for SIGTERM); Ctrl-C during an evaluation abandons that evaluation. A run refused
because another live run holds ``--out`` exits with 3, other refusals with 2. JSON files are
strict: an undefined value (e.g. ``mean_final_deviation`` when every evaluation episode
terminated) is ``null``, never ``NaN``.

``--resume`` takes a run directory (its ``model.zip``), ``model.zip``, ``best_model.zip`` or a
checkpoint, and always loads the statistics paired with that file (or refuses). Resuming into
the run's own directory (the default ``--out`` then) keeps its evaluation history and its best
model (replaced only by a strictly better evaluation), and evaluates / checkpoints at the next
multiple of the frequencies, never several times back to back.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

import flapenv

ALIASES = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}
#: files whose presence means a directory holds a run
RUN_FILES = ("model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl", "summary.json",
             "progress.json")
SEED_MAX = 2**31 - 1
EXIT_LOCKED = 3  # exit status when --out is held by another live run (2: other refusals, as argparse)


class RunError(Exception):
    """A run that cannot start (or continue) for a reason the user can fix: exit 2."""


class RunLocked(RunError):
    """``--out`` is held by another live run: exit :data:`EXIT_LOCKED`."""


def _alias(env_id):
    return next((k for k, v in ALIASES.items() if v == env_id), env_id.replace("/", "_"))


def _int_in(lo, hi=None, note=""):
    """argparse type: an integer in [lo, hi] (the option name is prefixed by argparse)."""
    rng = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}{note}"

    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {s!r}") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"must be {rng}, got {v}")
        return v
    return conv


def _run_dir_of(model_path: Path) -> Path:
    d = model_path.parent
    return d.parent if d.name == "checkpoints" else d


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def parse_args(argv=None):
    from controllers.ppo import PPO_CONFIGS, resolve_model_path, vecnormalize_path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default=None, help="env id or alias (hawkmoth, bird); default hawkmoth, or the resumed run's")
    ap.add_argument("--timesteps", type=_int_in(1), default=None,
                    help="total environment steps of the run, counted from 0 (on --resume: including the steps "
                         "already done; default: the resumed run's target, else the per-env config)")
    ap.add_argument("--n-envs", type=_int_in(1), default=None,
                    help="parallel envs (default: the resumed run's, else the per-env config)")
    ap.add_argument("--seed", type=_int_in(0, SEED_MAX), default=None, help="seed (default: the resumed run's, else 0)")
    ap.add_argument("--out", type=Path, default=None,
                    help="run directory (default runs/<alias>, or with --resume the resumed run's directory)")
    ap.add_argument("--overwrite", action="store_true", help="replace the run already in --out (a fresh run refuses otherwise)")
    ap.add_argument("--eval-freq", type=_int_in(0, note=" (0: never)"), default=100_000,
                    help="evaluate every this many steps (0: never); at most once per vector step")
    ap.add_argument("--eval-episodes", type=_int_in(1), default=100)
    ap.add_argument("--checkpoint-freq", type=_int_in(0, note=" (0: never)"), default=200_000,
                    help="checkpoint every this many steps (0: never)")
    ap.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs to <out>/tb")
    ap.add_argument("--resume", type=Path, default=None,
                    help="run directory, model.zip, best_model.zip or checkpoint .zip to continue from")
    ap.add_argument("--scalar-envs", action="store_true", help="SB3 make_vec_env over the scalar env instead of the native vector env")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)

    args.source = None  # metadata of the resumed run (progress.json / summary.json), if any
    if args.resume is not None:
        try:
            args.resume = resolve_model_path(args.resume)
            vp = vecnormalize_path(args.resume)
        except (FileNotFoundError, ValueError) as exc:
            ap.error(f"--resume: {exc}")
        if not vp.is_file():
            ap.error(f"--resume: {args.resume} has no VecNormalize statistics: expected {vp} (the pairing rule: "
                     f"model.zip <-> vecnormalize.pkl, best_model.zip <-> best_vecnormalize.pkl, "
                     f"checkpoints/ppo_<N>_steps.zip <-> checkpoints/ppo_vecnormalize_<N>_steps.pkl)")
        src = _run_dir_of(args.resume)
        args.source = _read_json(src / "progress.json") or _read_json(src / "summary.json") or {}
        if args.out is None:
            args.out = src
    source = args.source or {}
    if args.seed is None:
        args.seed = int(source.get("seed", 0))
    if args.n_envs is None and source.get("n_envs"):
        args.n_envs = int(source["n_envs"])
    env = args.env if args.env is not None else source.get("env_id", "hawkmoth")
    args.env_id = ALIASES.get(env, env)
    args.env = _alias(args.env_id)
    if args.env_id not in PPO_CONFIGS:
        ap.error(f"--env must be one of {sorted(ALIASES)} or {sorted(PPO_CONFIGS)}, got {env!r}")
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            ap.error("--tensorboard needs the tensorboard package: pip install tensorboard")
    if args.out is None:
        args.out = Path("runs") / args.env
    try:  # writable? (create it, and a file in it)
        args.out.mkdir(parents=True, exist_ok=True)
        probe = args.out / f".write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        ap.error(f"--out {args.out} is not a writable directory: {exc.strerror or exc}")
    args.same_dir = args.resume is not None and _run_dir_of(args.resume).resolve() == args.out.resolve()
    return args


# ---------------------------------------------------------------------------------------------
# the run directory: lock, state, strict JSON
# ---------------------------------------------------------------------------------------------
def acquire_lock(run_dir: Path):
    """Hold ``run_dir/.lock`` for the life of this process (``fcntl.flock``, released by the
    kernel when the process ends, however it ends). Raises RunError naming the holder."""
    import fcntl

    fd = os.open(run_dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise RunLocked(f"{run_dir} is in use by another train.py run (pid {holder}); wait for it to finish "
                       f"or choose another --out") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def existing_run_files(run_dir: Path):
    files = [f for f in RUN_FILES if (run_dir / f).exists()]
    ck = run_dir / "checkpoints"
    if ck.is_dir():
        files += [f"checkpoints/{p.name}" for p in sorted(ck.glob("ppo_*")) if p.suffix in (".zip", ".pkl")]
    return files


def strict(v):
    """JSON-ready copy: numpy scalars/arrays to Python, non-finite floats to ``None``."""
    if isinstance(v, dict):
        return {str(k): strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [strict(x) for x in v]
    if isinstance(v, np.ndarray):
        return strict(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, Path):
        return str(v)
    return v


def dumps(obj) -> bytes:
    return json.dumps(strict(obj), indent=1, allow_nan=False).encode()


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


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------
def main(argv=None):
    sig = Signals()
    sig.install()
    held = []  # the lock's file descriptor, closed (released) when the run ends
    try:
        args = parse_args(argv)
        return _run(args, sig, held)
    except RunError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return EXIT_LOCKED if isinstance(exc, RunLocked) else 2
    except KeyboardInterrupt:
        print("\ninterrupted before training started: nothing saved", file=sys.stderr)
        return 128 + (sig.requested or signal.SIGINT)
    finally:
        for fd in held:
            os.close(fd)
        sig.restore()


def _run(args, sig, held):
    from controllers.evaluate import evaluate_policy
    from controllers.ppo import (PPO_CONFIGS, SB3Policy, load_pair, make_ppo, make_training_env, policy_digest,
                                 save_pair, sha256, write_atomic)

    out = args.out
    held.append(acquire_lock(out))
    existing = existing_run_files(out)
    if existing and not args.same_dir:
        if not args.overwrite:
            raise RunError(f"{out} already holds a run ({', '.join(existing[:4])}{', ...' if len(existing) > 4 else ''}): "
                           f"continue it with --resume {out}, replace it with --overwrite, or choose another --out")
        for f in existing:
            (out / f).unlink()

    cfg = PPO_CONFIGS[args.env_id]
    n_envs = args.n_envs or cfg.n_envs
    source = args.source or {}
    prev = (_read_json(out / "progress.json") or _read_json(out / "summary.json") or {}) if args.same_dir else {}
    history = list(prev.get("history", []))
    best = prev.get("best")
    if best is None and (out / "best_model.zip").exists():  # a summary without "best": the first maximum
        periodic = [h for h in history if h.get("tag") == "periodic" and h.get("success_rate") is not None]
        if periodic:
            top = max(periodic, key=lambda h: h["success_rate"])
            best = {k: top.get(k) for k in ("timesteps", "success_rate", "mean_time_in_envelope_s")}
    checkpoints = list(prev.get("checkpoints", []))

    env = make_training_env(args.env_id, n_envs, args.seed, native=not args.scalar_envs, env_kwargs=cfg.env_kwargs)
    tb = str(out / "tb") if args.tensorboard else None
    resumed = None
    if args.resume is not None:
        try:
            model, vn, resumed = load_pair(args.resume, env=env, tensorboard_log=tb)
        except (FileNotFoundError, ValueError) as exc:
            raise RunError(f"--resume: {exc}") from None
        if tuple(vn.observation_space.shape) != tuple(env.observation_space.shape):
            raise RunError(f"--resume: {resumed['vecnormalize']} has observation shape {vn.observation_space.shape}, "
                           f"{args.env_id} has {env.observation_space.shape}")
        vn.set_venv(env.venv)
        vn.training = True
        env = vn
        model.set_env(env)
        resumed["timesteps"] = int(model.num_timesteps)
        resumed["policy_sha256"] = policy_digest(model)
        history.append({"tag": "resumed", "timesteps": int(model.num_timesteps), "from": resumed["model"]})
    else:
        model = make_ppo(env, cfg, seed=args.seed, tensorboard_log=tb)
    sig.mode = "train"  # from here a signal stops the run at the next step, with everything saved
    start = int(model.num_timesteps)
    target = args.timesteps or (source.get("target_timesteps") if args.resume is not None else None) or cfg.total_timesteps
    if target <= start:
        raise RunError(f"{args.resume} already has {start} steps; pass --timesteps above {start} to train further")

    def write(path, data):
        mode, sig.mode = sig.mode, "save"
        try:
            write_atomic(path, data)
        finally:
            sig.mode = mode

    def file_digests():
        return {f: sha256((out / f).read_bytes()) for f in RUN_FILES[:4] if (out / f).exists()}

    def state(**extra):
        return {"env_id": args.env_id, "seed": args.seed, "n_envs": n_envs, "target_timesteps": target,
                "timesteps": int(model.num_timesteps), "history": history, "best": best,
                "checkpoints": checkpoints, "resumed_from": resumed, **extra}

    def save_progress():
        write(out / "progress.json", dumps(state()))

    def save_model(path):
        mode, sig.mode = sig.mode, "save"
        try:
            save_pair(model, env, path, write=write)
        finally:
            sig.mode = mode

    def evaluate_now(tag):
        import pickle

        vn = pickle.loads(pickle.dumps(env))  # frozen copy of the normalisation statistics
        vn.training, vn.norm_reward = False, False
        mode, sig.mode = sig.mode, "eval"
        try:
            res = evaluate_policy(SB3Policy(model, vn), args.env_id, args.eval_episodes, seed=10_000 + args.seed,
                                  env_kwargs=cfg.env_kwargs)
        finally:
            sig.mode = mode
        res["timesteps"] = int(model.num_timesteps)
        res["tag"] = tag
        return res

    from stable_baselines3.common.callbacks import BaseCallback

    def next_multiple(n, freq):
        return (n // freq + 1) * freq if freq else None

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None
            self.next_eval = next_multiple(start, args.eval_freq)
            self.next_ckpt = next_multiple(start, args.checkpoint_freq)

        def _on_training_start(self):
            if not args.no_progress:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=target, initial=start, desc=f"PPO {args.env}", unit="step",
                                disable=None)  # no bar when stderr is not a terminal (CI logs)
            print(f"training {args.env_id}: steps {start} -> {target}, {n_envs} envs, seed {args.seed}, run directory "
                  f"{out} (Ctrl-C saves and stops)", flush=True)

        def _on_step(self):
            nonlocal best
            if sig.requested:
                return False
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            n = self.num_timesteps
            if self.next_eval is not None and n >= self.next_eval:
                self.next_eval = next_multiple(n, args.eval_freq)
                res = evaluate_now("periodic")
                history.append(res)
                improved = best is None or res["success_rate"] > best["success_rate"]
                msg = (f"[{n}] success {res['success_rate']:.0%}, time in envelope {res['mean_time_in_envelope_s']:.2f} s"
                       + (" (new best)" if improved else ""))
                (self.bar.write if self.bar is not None else print)(msg)
                sys.stdout.flush()
                if improved:
                    save_model(out / "best_model.zip")
                    best = {"timesteps": n, "success_rate": res["success_rate"],
                            "mean_time_in_envelope_s": res["mean_time_in_envelope_s"]}
                save_progress()
            if self.next_ckpt is not None and n >= self.next_ckpt:
                self.next_ckpt = next_multiple(n, args.checkpoint_freq)
                (out / "checkpoints").mkdir(exist_ok=True)
                save_model(out / "checkpoints" / f"ppo_{n}_steps.zip")
                checkpoints.append(n)
                save_progress()
                (self.bar.write if self.bar is not None else print)(f"[{n}] checkpoint checkpoints/ppo_{n}_steps.zip")
                sys.stdout.flush()
            return not sig.requested

        def close(self):
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    save_progress()
    if args.same_dir and (out / "summary.json").exists():
        # the summary describes the model about to be superseded: its content lives on in progress.json
        (out / "summary.json").unlink()
    cb = Progress()
    interrupted = None
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=target - start, callback=cb, reset_num_timesteps=args.resume is None,
                    tb_log_name="ppo")
    except KeyboardInterrupt:  # during a periodic evaluation
        interrupted = "periodic evaluation"
    finally:
        cb.close()
        sig.mode = "save"
    train_s = time.perf_counter() - t0
    if sig.requested and interrupted is None:
        interrupted = "training"
    save_model(out / "model.zip")
    summary = state(train_seconds=train_s, config={k: (list(v) if isinstance(v, tuple) else v)
                                                   for k, v in cfg.__dict__.items()})
    summary.update(complete=False, interrupted=interrupted is not None, interrupted_during=interrupted,
                   final=None, policy_sha256=policy_digest(model), files=file_digests())
    write(out / "summary.json", dumps(summary))  # consistent with model.zip from here on
    final = None
    if interrupted is None:
        sig.mode = "eval"  # a signal from here abandons the evaluation (KeyboardInterrupt)
        try:
            if sig.requested:
                raise KeyboardInterrupt
            print(f"final evaluation over {args.eval_episodes} seeded episodes ...", flush=True)
            final = evaluate_now("final")
            sig.mode = "save"
        except KeyboardInterrupt:
            final, interrupted = None, "final evaluation"
        sig.mode = "save"
    if final is not None:
        history.append(final)
        summary.update(history=history, complete=True, final=final)
        write(out / "summary.json", dumps(summary))
        save_progress()
    env.close()
    if interrupted is not None:
        summary.update(interrupted=True, interrupted_during=interrupted)
        write(out / "summary.json", dumps(summary))
        save_progress()
        signum = sig.requested or signal.SIGINT
        print(f"\ninterrupted during {interrupted} at {model.num_timesteps} steps; saved {out / 'model.zip'}, "
              f"{out / 'vecnormalize.pkl'} and {out / 'summary.json'} (\"interrupted\": true)")
        if interrupted == "final evaluation":
            print(f"training had finished: evaluate the saved policy with python -m controllers.evaluate, or train "
                  f"further with: python train.py --resume {out} --timesteps <more than {model.num_timesteps}>", flush=True)
        else:
            print(f"resume with: python train.py --resume {out} --timesteps {target}", flush=True)
        return 128 + int(signum)
    fin = summary["final"]
    print(f"\n{args.env_id}: {model.num_timesteps} steps in {train_s / 60:.1f} min; final evaluation over "
          f"{args.eval_episodes} seeded episodes: success {fin['success_rate']:.0%}, mean time in envelope "
          f"{fin['mean_time_in_envelope_s']:.2f} of {fin['episode_s']:.2f} s, mean cost {fin['mean_cost']:.2f}, "
          f"effort {fin['mean_effort']:.3f}")
    print(f"saved {out / 'model.zip'} and {out / 'vecnormalize.pkl'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
