"""Saved runs: model + statistics pairs, their hashes, run directories, ``latest`` pointers
and the lock of a live run.

Saved policies come in pairs, a model and the ``VecNormalize`` statistics it was trained with,
named by one rule (:func:`vecnormalize_path`)::

    model.zip                       <->  vecnormalize.pkl
    best_model.zip                  <->  best_vecnormalize.pkl       (<prefix>_model.zip in general)
    checkpoints/<algo>_<N>_steps.zip <-> checkpoints/<algo>_vecnormalize_<N>_steps.pkl  (SB3's naming)

SAC and TD3 also keep their replay buffer beside ``model.zip`` (``replay_buffer.pkl``), so that
an interrupted run resumes with the data it had. :func:`save_pair` writes the files of a pair
as one transaction (:func:`write_files`: every file to a temporary first, the renames only
once all of them are on disk, so a full disk or an unwritable directory leaves the previous
pair, and whatever else was in the transaction, exactly as it was) and records the SHA-256 of
the model file in the statistics and in the replay buffer (attribute ``model_sha256``), so that
:func:`load_pair` can refuse files that belong to another model. A policy is never loaded from
a run without its statistics: it would silently act on unnormalised observations.

The model and statistics files are pickles (the ``.zip`` holds pickled objects as well):
loading one runs whatever code it was made to run. Load them only from sources you trust.

Model files and statistics are pickles: unpickling one runs any code it holds, so they are to be
loaded only from trusted sources. :func:`save_pair` therefore also writes a small JSON record of
the pair's SHA-256 (:func:`pair_record_path`: ``model.zip`` <-> ``model.pair.json``), and
:func:`load_pair` compares the files with it (:func:`check_pair_record`) *before* anything is
unpickled; a pair without a record (saved by an earlier version: then the ``files`` digests of
the run's ``summary.json`` serve, where they cover the files) is refused with
:class:`UnrecordedPickle` unless the caller trusts it (``trust_pickles=True``, on the command
lines ``--trust-pickles``).

Run directories made by ``train.py`` are named ``<env>__<algo>__s<seed>__<YYYYmmdd-HHMMSS>`` and
``<env>__<algo>/latest`` points at the last one that saved a model (a symlink, or a one-line
text file holding the relative path where symlinks are not available);
:func:`resolve_model_path` accepts a run directory, such a pointer, the directory holding it,
or a model ``.zip``. A live run holds ``<run>/.lock`` (:func:`acquire_lock`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import re
import tempfile
import zipfile
from pathlib import Path

from flapenv.jsonio import dumps

from .builders import algo_class

__all__ = ["RUNS", "RUN_FILES", "RUN_NAME_RE", "RunError", "RunLocked", "run_name", "latest_pointer",
           "point_latest", "read_pointer", "resolve_model_path", "run_dir_of", "run_metadata", "PAIRING",
           "sha256", "vecnormalize_path", "replay_buffer_path", "write_files", "pair_files", "save_pair",
           "detect_algo", "load_pair", "policy_digest", "acquire_lock", "existing_run_files", "saved_steps",
           "newest_checkpoint", "pair_record_path", "check_pair_record", "UnrecordedPickle", "follows_pairing_rule"]

RUNS = Path("runs")  # where runs without --out go
#: files whose presence means a directory holds a run
RUN_FILES = ("model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl", "replay_buffer.pkl",
             "summary.json", "progress.json")


class RunError(Exception):
    """A run that cannot start (or continue) for a reason the user can fix: exit 2."""


class RunLocked(RunError):
    """The run directory is held by another live run: exit :data:`controllers.cli.EXIT_LOCKED`."""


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


# ---------------------------------------------------------------------------------------------
# saved model + statistics pairs
# ---------------------------------------------------------------------------------------------
PAIRING = ("model.zip <-> vecnormalize.pkl, <prefix>_model.zip <-> <prefix>_vecnormalize.pkl "
           "(best_model.zip <-> best_vecnormalize.pkl), <prefix>_<N>_steps.zip <-> "
           "<prefix>_vecnormalize_<N>_steps.pkl (checkpoints)")


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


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


def follows_pairing_rule(model_path) -> bool:
    """Whether a model file is named by the pairing rule (a run's model, best model or
    checkpoint), i.e. whether its run's files describe it."""
    try:
        vecnormalize_path(model_path)
    except ValueError:
        return False
    return True


def pair_record_path(model_path) -> Path:
    """The JSON record of the SHA-256 of a saved pair (``<stem>.zip`` <-> ``<stem>.pair.json``)."""
    p = Path(model_path)
    return p.with_name(f"{_stem(p)}.pair.json")


class UnrecordedPickle(ValueError):
    """Pickled files with no record of their SHA-256 to check before unpickling them."""


_ROLE = {"model": "model", "vecnormalize": "statistics", "replay_buffer": "replay buffer"}


def check_pair_record(model_path, files, *, trust_pickles=False) -> str:
    """Compare files about to be unpickled with the record saved with their model, before any
    of them is unpickled.

    Parameters
    ----------
    model_path : path-like
        The model ``.zip``.
    files : dict
        ``{role: (path, bytes)}`` for the roles ``"model"``, ``"vecnormalize"`` and
        ``"replay_buffer"`` that will be loaded (the bytes that will be unpickled).
    trust_pickles : bool
        Accept files that have no record (never files that contradict one).

    Returns
    -------
    str
        How they were checked: ``"record"`` (:func:`pair_record_path`), ``"summary"`` (the
        ``files`` digests of the run's ``summary.json``) or ``"trusted"`` (no record).

    Raises
    ------
    ValueError
        A file whose SHA-256 is not the recorded one ("... belongs to another model ...").
    UnrecordedPickle
        No record covers the files and ``trust_pickles`` is false.
    """
    mp = Path(model_path)
    digests = {role: sha256(data) for role, (_, data) in files.items()}
    rp = pair_record_path(mp)
    record = _read_json(rp) if rp.is_file() else None
    if isinstance(record, dict):
        # the record is written before the files and keeps the pair it replaces ("previous"), so
        # that a save stopped half-way leaves either set whole, or a torn pair that matches neither
        for known in (record, record.get("previous")):
            if isinstance(known, dict) and all(known.get(f"{role}_sha256") == digests[role] for role in files):
                return "record"
        prev = record.get("previous")
        if isinstance(prev, dict) and prev.get("model_sha256") == digests["model"]:
            record = prev  # the model of the pair being replaced: say what does not belong to it
        for role, (path, _) in files.items():
            want = record.get(f"{role}_sha256")
            if want == digests[role]:
                continue
            if role == "model":
                raise ValueError(f"{path} is not the model recorded in {rp} (its SHA-256 differs): changed after it "
                                 f"was saved, or saved over by a version that writes no record; refusing to load it "
                                 f"(if you trust the files, remove {rp.name} and load them with --trust-pickles)")
            if want is None:
                raise ValueError(f"{path} belongs to another model than {mp}: {rp} records no {_ROLE[role]} with it")
            raise ValueError(f"{path} belongs to another model than {mp} (its SHA-256 is not the one recorded in "
                             f"{rp}); refusing to load it")
        return "record"
    run = run_dir_of(mp)
    summary = _read_json(run / "summary.json") if follows_pairing_rule(mp) else None
    known = summary.get("files") if isinstance(summary, dict) else None
    if isinstance(known, dict):
        names = {role: os.path.relpath(Path(path).resolve(), run.resolve()) for role, (path, _) in files.items()}
        if all(names[role] in known for role in files):
            for role, (path, _) in files.items():
                if known[names[role]] != digests[role]:
                    raise ValueError(f"{path} belongs to another model than {mp} (its SHA-256 is not the one "
                                     f"{run / 'summary.json'} records); refusing to load it")
            return "summary"
    if trust_pickles:
        return "trusted"
    raise UnrecordedPickle(
        f"{mp} has no record of its files' SHA-256 ({rp.name}, saved with every model since this version), so "
        f"{', '.join(str(p) for p, _ in files.values())} cannot be checked before they are unpickled. Model and "
        f"statistics files are pickles that can run any code they hold: if you trust where they came from, load "
        f"them with --trust-pickles (trust_pickles=True)")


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


def _pair_on_disk(model_path):
    """The record of the pair a save is about to replace: the set of the current record whose
    model is the file on disk (None when there is none: files without a record stay so)."""
    mp = Path(model_path)
    if not mp.is_file():
        return None
    digest = sha256(mp.read_bytes())
    old = _read_json(pair_record_path(mp)) if pair_record_path(mp).is_file() else None
    if isinstance(old, dict):
        for known in (old, old.get("previous")):
            if isinstance(known, dict) and known.get("model_sha256") == digest:
                return {k: v for k, v in known.items() if k != "previous"}
    return None


def write_files(files) -> None:
    """Write several files as one transaction: ``files`` is a sequence of ``(path, bytes)``.

    Every file goes first to a uniquely named temporary beside its target, flushed to disk; only
    when all of them are written are they renamed over their targets, in the given order, back
    to back (a rename needs no space: a full disk cannot stop it half-way). Any failure before
    the renames (a full disk, a file too large, an unwritable directory) removes the temporaries
    and leaves every target as it was; the ``OSError`` propagates, with the target it failed on
    as its ``target`` attribute."""
    staged = []
    path = None
    try:
        for path, data in files:
            path = Path(path)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            staged.append((tmp, path))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode() if isinstance(data, str) else data)
                fh.flush()
                os.fsync(fh.fileno())
        for tmp, path in staged:
            os.replace(tmp, path)
    except OSError as exc:
        exc.target = path  # the file that could not be written (``filename`` may be its temporary)
        raise
    finally:
        for tmp, _ in staged:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass


def pair_files(model, vecnormalize, model_path, *, replay_buffer=False):
    """The files of a saved pair, ``([(path, bytes), ...], model_sha256, vecnormalize_sha256)``:
    first the pair record (:func:`pair_record_path`: the SHA-256 of every file, and those of the
    pair it replaces as ``"previous"``), then the statistics (and with ``replay_buffer`` the
    replay buffer of an off-policy model) tagged with the model's SHA-256, the model last (see
    :func:`write_files`). At every moment of the renames the files on disk match one of the two
    records or are a torn pair that matches neither, which :func:`load_pair` refuses."""
    model_path = Path(model_path)
    buf = io.BytesIO()
    model.save(buf)
    zbytes = buf.getvalue()
    digest = sha256(zbytes)
    pbytes = _tagged_pickle(vecnormalize, digest)
    record = {"model": model_path.name, "model_sha256": digest, "vecnormalize": vecnormalize_path(model_path).name,
              "vecnormalize_sha256": sha256(pbytes)}
    files = []
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        rbytes = _tagged_pickle(model.replay_buffer, digest)
        record.update(replay_buffer=replay_buffer_path(model_path).name, replay_buffer_sha256=sha256(rbytes))
        files.append((replay_buffer_path(model_path), rbytes))
    files += [(vecnormalize_path(model_path), pbytes), (model_path, zbytes)]
    record["previous"] = _pair_on_disk(model_path)
    files.insert(0, (pair_record_path(model_path), (dumps(record) + "\n").encode()))
    return files, digest, sha256(pbytes)


def save_pair(model, vecnormalize, model_path, *, write=None, replay_buffer=False, extra=()):
    """Save a model and its statistics as one transaction (:func:`write_files`), the statistics
    tagged with the model's SHA-256 and every file's SHA-256 in the pair record (:func:`pair_files`);
    with ``replay_buffer`` (off-policy models) also the replay buffer, tagged alike; ``extra``
    ``(path, bytes)`` files (a run's summary) land in the same transaction, after the pair.
    Returns ``(model_sha256, vecnormalize_sha256)``.

    ``write(path, bytes)``, when given, writes each file on its own instead (no transaction:
    for callers that route every write through their own function)."""
    files, digest, vdigest = pair_files(model, vecnormalize, model_path, replay_buffer=replay_buffer)
    files += list(extra)
    if write is None:
        write_files(files)
    else:
        for path, data in files:
            write(path, data)
    return digest, vdigest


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
    algo = run_metadata(model_path).get("algo") if follows_pairing_rule(model_path) else None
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


def load_pair(path, *, env=None, algo=None, replay_buffer=False, trust_pickles=False, **load_kwargs):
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
    trust_pickles : bool
        Load files that have no record of their SHA-256 (:func:`check_pair_record`): only
        for files from a trusted source (they are pickles).

    Returns
    -------
    model, vecnormalize, info
        ``info`` holds the algorithm, the paths and SHA-256 of the files and how they were
        checked (``"checked"``: ``"record"``, ``"summary"`` or ``"trusted"``).

    Raises
    ------
    FileNotFoundError
        No model, or no statistics under the name the pairing rule gives.
    ValueError
        The statistics (or the replay buffer) are tagged with another model's SHA-256, or the
        model file is not an SB3 model.
    UnrecordedPickle
        (a ValueError) No record of the files' SHA-256 and not ``trust_pickles``.
    """
    mp = resolve_model_path(path)
    vp = vecnormalize_path(mp)
    if not vp.is_file():
        raise FileNotFoundError(
            f"{mp} has no VecNormalize statistics: expected {vp} ({PAIRING}); without them the policy "
            f"would act on unnormalised observations")
    algo = algo or detect_algo(mp)  # (reads the zip's JSON, unpickles nothing)
    zbytes, pbytes = mp.read_bytes(), vp.read_bytes()
    rp = replay_buffer_path(mp)
    rbytes = rp.read_bytes() if replay_buffer and rp.is_file() else None
    files = {"model": (mp, zbytes), "vecnormalize": (vp, pbytes)}
    if rbytes is not None:
        files["replay_buffer"] = (rp, rbytes)
    checked = check_pair_record(mp, files, trust_pickles=trust_pickles)  # before anything is unpickled
    vn = pickle.loads(pbytes)
    tag = vars(vn).get("model_sha256")  # (getattr recurses on an unpickled VecEnvWrapper lacking venv)
    if tag is not None and tag != sha256(zbytes):
        raise ValueError(f"{vp} belongs to another model than {mp} (its model_sha256 does not match)")
    model = algo_class(algo).load(io.BytesIO(zbytes), env=env, device="cpu", **load_kwargs)
    info = {"algo": algo, "model": str(mp), "model_sha256": sha256(zbytes), "vecnormalize": str(vp),
            "vecnormalize_sha256": sha256(pbytes), "tagged": tag is not None, "replay_buffer": None,
            "checked": checked}
    if rbytes is not None and hasattr(model, "replay_buffer"):
        rb = pickle.loads(rbytes)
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




# ---------------------------------------------------------------------------------------------
# the directory of a live run
# ---------------------------------------------------------------------------------------------
def acquire_lock(run_dir: Path):
    """Hold ``run_dir/.lock`` for the life of this process (``fcntl.flock``, released by the
    kernel when the process ends, however it ends). Returns the file descriptor; raises
    :class:`RunLocked` naming the holder."""
    import fcntl

    fd = os.open(Path(run_dir) / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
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
    """The files of :data:`RUN_FILES` and the checkpoints that ``run_dir`` holds."""
    run_dir = Path(run_dir)
    files = [f for f in RUN_FILES if (run_dir / f).exists()]
    ck = run_dir / "checkpoints"
    if ck.is_dir():
        files += [f"checkpoints/{p.name}" for p in sorted(ck.glob("*_steps.*")) if p.suffix in (".zip", ".pkl")]
    return files


def saved_steps(model_path):
    """The environment steps a saved model had taken (``num_timesteps`` in the model file), or
    None when the file cannot be read."""
    try:
        return int(_zip_data(model_path).get("num_timesteps"))
    except (ValueError, TypeError):
        return None


def newest_checkpoint(run_dir: Path):
    """The checkpoint of ``run_dir`` with the most steps that has its statistics beside it,
    ``(path, steps)``, or None."""
    found = []
    for p in (Path(run_dir) / "checkpoints").glob("*_steps.zip"):
        m = re.fullmatch(r".*_(\d+)_steps", p.name[:-4])
        if m and vecnormalize_path(p).is_file():
            found.append((int(m.group(1)), p))
    if not found:
        return None
    steps, path = max(found)
    return path, steps
