"""The one command-line vocabulary of the flapenv tools, and its validation.

``python train.py``, ``python -m controllers.evaluate``, ``python -m controllers.sweep`` and
``python -m controllers.video`` build their parsers from the functions here, so that an option
is spelled, parsed, checked and explained the same way in every tool:

==================  ==========================================================================
``--env``           one or more tasks: aliases of :data:`flapenv.registry.TASKS`
                    (``hawkmoth``, ``bird``, ``hawkmoth_altitude``, ...) or full ids; a tool
                    that runs one task at a time takes one
``--seeds``         run seeds: integers in [0, 2**31 - 1], a list and/or ranges (``0-4``,
                    ``0,3,7``, ``0-2 10``); seed ``s`` trains an agent with seed ``s`` and
                    picks the seeded episodes it is evaluated on (:func:`episode_seed`); a tool
                    that makes one run at a time takes one
``--episodes``      seeded evaluation episodes (per scenario, per seed), >= 1
``--episode-seed``  seed of the first evaluation episode of seed 0 (see :func:`episode_seed`)
``--out``           where the tool writes what it makes (a run or sweep directory, a video)
``--json``          also write the results as strict JSON to this file (``-``: stdout)
``--trust-pickles`` load saved model/statistics files that carry no hash record (see below)
``--no-progress``   no progress bar and no progress lines
``--timesteps``     environment steps of RL training, >= 1
``--set``           ``KEY=VALUE`` / ``ALGO.KEY=VALUE``: override a tuned RL setting (repeatable)
==================  ==========================================================================

Exit status: :data:`EXIT_OK` 0 done; :data:`EXIT_FAILED` 1 ran but did not succeed (a sweep
with failed trials); :data:`EXIT_USAGE` 2 a bad command line or a request the tool refuses
(printed as ``prog: error: ...``, as argparse does, never a traceback); :data:`EXIT_LOCKED` 3
a run directory held by another live run; :data:`EXIT_INTERRUPTED` 130 stopped by Ctrl-C
(128 + the signal number in general: 143 for SIGTERM).

Output locations are checked when the command line is parsed, before any work starts
(:func:`output_type`, :func:`writable_path`): a place that cannot be written is a usage error,
never a traceback after an hour of work.

Saved models (SB3 ``.zip``) and ``VecNormalize`` statistics (``.pkl``) are pickles: loading one
can run any code it holds. Load them only from sources you trust. The tools load the statistics
and the replay buffer of a run only after their SHA-256 matches the record saved with the model
(:func:`controllers.agents.storage.check_pair_record`); files without a record are refused unless
``--trust-pickles`` (:data:`TRUST_PICKLES_HELP`) says to load them anyway.

Spellings of earlier versions (``--seed``, ``--eval-seed``, ``--eval-episodes``, ...) are
accepted for one release by :func:`add_deprecated`, which prints a note naming the new
spelling on stderr. JSON output goes through :mod:`flapenv.jsonio` (strict: ``NaN`` is
``null``), argument checks through :mod:`flapenv.checks`.

A tool's ``build_parser()`` adds these options (and its own) to :func:`parser`; its
``main(argv=None)`` returns its exit status and its ``__main__`` block is
``sys.exit(cli.run(main, prog=PROG))``, which turns Ctrl-C into 130 and a :class:`UsageError`
raised after parsing into ``prog: error: ...`` and 2. A new option every tool should share goes
here, as one more ``add_...`` function.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import flapenv.registry as registry  # (the module: the package also holds gymnasium's registry under that name)
from flapenv import checks, jsonio
from flapenv.checks import writable_path

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_LOCKED", "EXIT_INTERRUPTED", "SEED_MAX",
           "EPISODE_SEED_STRIDE", "UsageError", "parser", "add_env", "add_seeds", "add_episodes",
           "add_episode_seed", "add_out", "add_json", "add_no_progress", "add_timesteps", "add_set",
           "add_deprecated", "add_trust_pickles", "TRUST_PICKLES_HELP", "output_type", "writable_path",
           "integer_type", "number_type", "env_type", "seeds_type", "parse_seeds", "parse_sets",
           "episode_seed", "write_json", "dir_write_problem", "file_write_problem", "run"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_LOCKED = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT
SEED_MAX = 2**31 - 1  # numpy's and SB3's seeds are 32-bit
MAX_SEEDS = 100_000  # in one range: a typo such as 0-20000000 is refused, not expanded
#: the episodes of run seed s start at episode_seed + EPISODE_SEED_STRIDE * s (paired across methods)
EPISODE_SEED_STRIDE = 10_000


class UsageError(Exception):
    """A request the tool refuses for a reason the user can fix (exit :data:`EXIT_USAGE`)."""


# ---------------------------------------------------------------------------------------------
# values
# ---------------------------------------------------------------------------------------------
def _checked(check, text):
    """Run a :mod:`flapenv.checks` check inside an argparse ``type``: its message, without the
    parameter name (argparse prefixes ``argument --option:``)."""
    try:
        return check()
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        if isinstance(exc, TypeError):  # not a number at all: show what was typed
            msg = msg.rsplit(", got ", 1)[0] + f", got {text!r}"
        raise argparse.ArgumentTypeError(msg[len("value "):] if msg.startswith("value ") else msg) from None


def integer_type(lo: Optional[int] = None, hi: Optional[int] = None) -> Callable[[str], int]:
    """argparse ``type``: an integer in ``[lo, hi]`` (``None``: unbounded)."""

    rng = f"in [{'-inf' if lo is None else lo}, {'inf)' if hi is None else f'{hi}]'}"  # exact bounds (2**31 - 1)

    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {text!r}") from None
        try:
            return checks.integer("value", v, lo=lo, hi=hi)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {v}") from None

    conv.__name__ = "integer"
    return conv


def number_type(lo: Optional[float] = None, hi: Optional[float] = None, *, lo_open=False,
                unit: str = "") -> Callable[[str], float]:
    """argparse ``type``: a finite number within the bounds."""

    def conv(text):
        try:
            v = float(text)
        except ValueError:
            v = text
        return _checked(lambda: checks.number("value", v, lo=lo, hi=hi, lo_open=lo_open, unit=unit), text)

    conv.__name__ = "number"
    return conv


def env_type(text: str) -> str:
    """argparse ``type``: a task alias or full id -> its alias."""
    try:
        return registry.task(text).alias
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"unknown task {text!r}; one of {', '.join(registry.TASKS)} (or their flapenv/... ids)") from None


def output_type(*, directory: bool = False, suffixes: Optional[Sequence[str]] = None,
                stdout: bool = False) -> Callable[[str], Path]:
    """argparse ``type`` of an output location (``--out``, ``--json``, ``--tensorboard``, ...):
    the Path, checked with :func:`writable_path` while the command line is parsed, so that an
    unwritable place is ``prog: error: argument --json: cannot write ...`` (exit 2) before the
    work starts. ``stdout``: ``-`` means standard output (returned as ``Path("-")``)."""

    def conv(text):
        if stdout and text == "-":
            return Path("-")
        try:
            return writable_path(text, directory=directory, suffixes=suffixes)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    conv.__name__ = "directory" if directory else "path"
    return conv


def parse_seeds(items: Iterable) -> tuple:
    """Seeds from a list of words, each an integer, a range ``lo-hi`` or a comma-separated list
    of them: ``["0-4"]`` -> ``(0, 1, 2, 3, 4)``, ``["0", "3,7", "10-11"]`` -> ``(0, 3, 7, 10,
    11)``. Integers are taken as they are. Raises ValueError naming the bad word (order kept;
    every seed in [0, :data:`SEED_MAX`])."""
    out = []
    for it in items:
        if checks.is_integer(it):
            if not 0 <= it <= SEED_MAX:
                raise ValueError(f"seeds must be integers in [0, {SEED_MAX}], got {it}")
            out.append(int(it))
            continue
        for part in str(it).split(","):
            part = part.strip()
            if not part:
                continue
            a, dash, b = part[1:].partition("-") if part.startswith("-") else part.partition("-")
            a = part[0] + a if part.startswith("-") else a  # "-1": a negative integer, not a range
            try:
                lo, hi = int(a), int(b if dash else a)
            except ValueError:
                raise ValueError(f"seeds: {part!r} is not an integer or a range like 0-4") from None
            if hi < lo:
                raise ValueError(f"seeds: empty range {part!r}")
            for s in (lo, hi):
                if not 0 <= s <= SEED_MAX:
                    raise ValueError(f"seeds must be integers in [0, {SEED_MAX}], got {s}")
            if hi - lo >= MAX_SEEDS:
                raise ValueError(f"seeds: {part!r} holds {hi - lo + 1} seeds, more than {MAX_SEEDS}")
            out.extend(range(lo, hi + 1))
    return tuple(out)


def seeds_type(text: str) -> tuple:
    """argparse ``type``: one word of ``--seeds`` -> its seeds (:func:`parse_seeds`)."""
    try:
        return parse_seeds([text])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("seeds: ")) from None


def episode_seed(base: int, seed: int) -> int:
    """The seed of the first evaluation episode of run seed ``seed``: ``base +``
    :data:`EPISODE_SEED_STRIDE` ``* seed`` (the episodes are this and the following seeds), so
    that every method with one seed is evaluated on the same episodes."""
    return int(base) + EPISODE_SEED_STRIDE * int(seed)


def parse_sets(items: Iterable[str], *, algos: Sequence[str] = ()) -> dict:
    """``--set`` words -> ``{algo or None: {key: value}}``: ``KEY=VALUE`` (``None``: every
    algorithm of the run) or ``ALGO.KEY=VALUE`` when ``ALGO`` is one of ``algos``. Values stay
    strings (the configuration types them). Raises ValueError naming the bad word."""
    out = {}
    for item in items:
        key, eq, value = str(item).partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"--set expects KEY=VALUE or ALGO.KEY=VALUE, got {item!r}")
        algo, dot, setting = key.partition(".")
        if dot and algo in algos:
            if not setting.strip():
                raise ValueError(f"--set expects ALGO.KEY=VALUE, got {item!r}")
            out.setdefault(algo, {})[setting.strip()] = value
        else:
            out.setdefault(None, {})[key] = value
    return out


# ---------------------------------------------------------------------------------------------
# options
# ---------------------------------------------------------------------------------------------
class _Words(argparse.Action):
    """``nargs="+"`` that flattens (``--seeds 0-2 5``), refuses duplicates and, with
    ``most``, more values than the tool takes; the last occurrence of the option wins."""

    def __init__(self, option_strings, dest, most=None, what="values", **kw):
        self.most, self.what = most, what
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        flat = []
        for v in values:
            flat.extend(v if isinstance(v, (tuple, list)) else [v])
        dup = sorted({v for v in flat if flat.count(v) > 1}, key=flat.index)
        if dup:
            raise argparse.ArgumentError(self, f"duplicate {self.what}: {', '.join(map(str, dup))}")
        if self.most is not None and len(flat) > self.most:
            raise argparse.ArgumentError(self, f"{parser.prog} takes {self.most} of them per run, got {len(flat)}"
                                               f" ({' '.join(map(str, flat))})" + _many_hint(self.dest))
        setattr(namespace, self.dest, list(flat))


def _many_hint(dest):
    return "; python -m controllers.sweep runs several" if dest in ("env", "seeds") else ""


def parser(prog: str, doc: Optional[str] = None, *, description: Optional[str] = None) -> argparse.ArgumentParser:
    """The parser of a tool: ``prog`` as its users type it (``train.py``, ``python -m
    controllers.sweep``), the module doc as the help text (kept as written)."""
    return argparse.ArgumentParser(prog=prog, description=description if description is not None else doc,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def add_env(ap, *, many: bool = True, default=("hawkmoth",), help: Optional[str] = None):
    """``--env TASK [TASK ...]`` -> ``args.env``, a list of aliases (``default`` None: None when
    not given, for a default the tool decides later). ``many=False``: at most one."""
    ap.add_argument("--env", nargs="+", type=env_type, default=None if default is None else list(default),
                    action=_Words, most=None if many else 1, what="tasks", metavar="TASK",
                    help=(help or "tasks") + f": aliases {', '.join(registry.TASKS)} or full ids"
                    + ("" if default is None else f" (default {' '.join(default)})"))


def add_seeds(ap, *, many: bool = True, default=(0,), help: Optional[str] = None):
    """``--seeds SEED [SEED ...]`` (integers, lists, ranges) -> ``args.seeds``, a list of ints
    (``default`` and ``many`` as :func:`add_env`)."""
    ap.add_argument("--seeds", nargs="+", type=seeds_type, default=None if default is None else list(default),
                    action=_Words, most=None if many else 1, what="seeds", metavar="SEEDS",
                    help=(help or "run seeds") + ": integers in [0, 2**31 - 1], a list and/or ranges such as 0-4"
                    + ("" if default is None else f" (default {' '.join(map(str, default))})"))


def add_episodes(ap, *, default: int = 100, help: Optional[str] = None):
    """``--episodes N`` (>= 1) -> ``args.episodes``."""
    ap.add_argument("--episodes", type=integer_type(1), default=default, metavar="N",
                    help=(help or "seeded evaluation episodes") + f" (default {default})")


def add_episode_seed(ap, *, default: int, help: Optional[str] = None):
    """``--episode-seed SEED`` -> ``args.episode_seed``."""
    ap.add_argument("--episode-seed", type=integer_type(0, SEED_MAX), default=default, metavar="SEED",
                    help=(help or "seed of the first evaluation episode of run seed 0; run seed s starts at "
                                  f"SEED + {EPISODE_SEED_STRIDE} s") + f" (default {default})")


def add_out(ap, *, help: str, required: bool = False, default=None, kind: Optional[str] = None):
    """``--out PATH`` -> ``args.out`` (a Path, or ``default``). ``kind`` ``"file"`` or ``"dir"``:
    checked writable while parsing (:func:`output_type`); None: any path (the tool checks)."""
    typ = Path if kind is None else output_type(directory=checks.choice("kind", kind, ("file", "dir")) == "dir")
    ap.add_argument("--out", type=typ, default=default, required=required, metavar="PATH", help=help)


def add_json(ap, *, help: Optional[str] = None):
    """``--json PATH`` -> ``args.json`` (a Path, ``-`` for stdout, or None), checked writable
    while parsing (:func:`output_type`); write it with :func:`write_json`."""
    ap.add_argument("--json", type=output_type(stdout=True), default=None, metavar="PATH",
                    help=help or "also write the results as strict JSON to PATH (-: stdout)")


#: the help text of ``--trust-pickles`` (for tools that add the option themselves)
TRUST_PICKLES_HELP = ("load saved model and statistics files that carry no hash record (saved by an earlier version, "
                      "or not by train.py). These files are pickles: loading one can run any code it holds; load "
                      "them only from sources you trust")


def add_trust_pickles(ap):
    """``--trust-pickles`` -> ``args.trust_pickles``: load model/statistics pickles without a
    hash record (:data:`TRUST_PICKLES_HELP`)."""
    ap.add_argument("--trust-pickles", action="store_true", help=TRUST_PICKLES_HELP)


def add_no_progress(ap):
    """``--no-progress`` -> ``args.no_progress``."""
    ap.add_argument("--no-progress", action="store_true", help="no progress bar and no progress lines")


def threads_type(text: str):
    """argparse ``type``: ``auto`` or an integer >= 1 (the envs' ``num_threads``)."""
    if text == "auto":
        return text
    return integer_type(1)(text)


threads_type.__name__ = "threads"


def add_threads(ap, *, default="auto", help: Optional[str] = None):
    """``--threads N|auto`` -> ``args.threads``: the native vector envs' ``num_threads``."""
    ap.add_argument("--threads", type=threads_type, default=default, metavar="N|auto",
                    help=help or "threads the episodes' physics is split over (results are identical for "
                                 "any count; auto: the cores this process may use)")


def add_timesteps(ap, *, default=None, help: Optional[str] = None):
    """``--timesteps N`` (>= 1) -> ``args.timesteps``."""
    ap.add_argument("--timesteps", type=integer_type(1), default=default, metavar="N",
                    help=help or "environment steps of RL training")


def add_set(ap, *, help: Optional[str] = None):
    """``--set KEY=VALUE`` (repeatable) -> ``args.set``, the words (read with :func:`parse_sets`)."""
    ap.add_argument("--set", action="append", default=[], metavar="[ALGO.]KEY=VALUE",
                    help=help or "override a tuned RL setting (repeatable), e.g. learning_rate=1e-3, "
                                 "ppo.net_arch=128,128")


class _Deprecated(argparse.Action):
    """An earlier spelling: a note on stderr, then the value stored as the new option would."""

    def __init__(self, option_strings, dest, new=None, wrap=None, **kw):
        self.new, self.wrap = new, wrap
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog}: note: {option_string} is deprecated, use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, self.wrap(values) if self.wrap else values)


def add_deprecated(ap, old: str, new: str, dest: str, *, type=None, nargs=None, wrap=None, const=None):
    """Accept ``old`` for one release as a hidden spelling of ``new`` (stored in ``dest``, after
    ``wrap(value)`` when given, e.g. ``lambda s: [s]`` for a single seed); prints
    ``prog: note: OLD is deprecated, use NEW`` on stderr. ``nargs=0`` with ``const``: a flag."""
    kw = dict(dest=dest, action=_Deprecated, new=new, wrap=wrap, help=argparse.SUPPRESS, default=argparse.SUPPRESS)
    if nargs == 0:
        kw.update(nargs=0, wrap=lambda _: const)
    else:
        kw.update(type=type, nargs=nargs)
    ap.add_argument(old, **kw)


# ---------------------------------------------------------------------------------------------
# output and the exit status
# ---------------------------------------------------------------------------------------------
def write_json(path, obj) -> None:
    """Strict JSON of ``obj`` (:func:`flapenv.jsonio.dumps`) to ``path`` (atomically, parent
    directories made), or to stdout when ``path`` is ``-``."""
    if str(path) == "-":
        sys.stdout.write(jsonio.dumps(obj) + "\n")
        sys.stdout.flush()
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    jsonio.write_json(path, obj)


def dir_write_problem(path) -> Optional[str]:
    """Why ``path`` cannot be a directory this process writes into, or None when it can (then
    the directory is made, with its parents): :func:`flapenv.checks.writable_path`. For checking
    a tool's output directories before any work starts."""
    try:
        writable_path(path, directory=True)
        Path(path).mkdir(parents=True, exist_ok=True)
    except ValueError as exc:
        return str(exc)
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def file_write_problem(path) -> Optional[str]:
    """Why ``path`` cannot be written as a file, or None (:func:`flapenv.checks.writable_path`;
    the file itself is neither made nor touched)."""
    try:
        writable_path(path)
    except ValueError as exc:
        return str(exc)
    return None


def run(main: Callable[..., Optional[int]], argv=None, *, prog: Optional[str] = None) -> int:
    """``main(argv)``'s exit status, with a :class:`UsageError` printed as ``prog: error: ...``
    (2) and Ctrl-C as ``prog: interrupted`` (130). For the ``__main__`` block of a tool."""
    prog = prog or Path(sys.argv[0]).name
    try:
        rc = main(argv)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if rc is None else int(rc)
