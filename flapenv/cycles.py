"""Trim cycles: Floquet-verified periodic orbits that the environments fly around.

A :class:`TrimCycle` holds one periodic orbit on a uniform phase grid (states, the
state-transition matrix from the grid start, trim inputs, Floquet multipliers and eigenvectors),
the model parameters it was solved for, and the *periodic Floquet basis*
``P(t) = Φ(t, 0) V exp(−Λ t)`` in which a small deviation ``δx(t) = P(t) c(t)`` has coordinates
that evolve as ``c_i(t) = c_i(0) exp(λ_i t)``.

This module is the data type and its (validated) loading only; ``python -m flapenv.cycles`` shows
the shipped cycles. Solving, the on-disk cache of cycles for non-default parameters and
regeneration of the shipped files live in :mod:`flapenv.trimming`
(``python -m flapenv.trimming --regenerate``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from flapenv.jsonio import dumps, write_atomic

DATA_DIR = Path(__file__).parent / "data"
#: The command that regenerates the shipped files (named in every load error).
REGENERATE = "python -m flapenv.trimming --regenerate"
#: Largest accepted relative periodicity residual |x(T) − x(0)| / max|x| of a loaded cycle.
PERIODICITY_TOL = 1e-6

__all__ = ["TrimCycle", "TrimFileError", "DATA_DIR", "REGENERATE", "SHIPPED", "load_trim", "params_record", "summary",
           "array_checksum"]

#: The shipped cycles, ``flapenv/data/<name>_trim.npz``, and the flier each belongs to: the two
#: reference cycles (hawkmoth hover, bird level flight) and the bird's climbing and descending
#: cycles of its flapping-amplitude family (the targets of ``flapenv/BirdClimb-v0``).
SHIPPED = {"hawkmoth": "hawkmoth", "bird": "bird", "bird_climb": "bird", "bird_descend": "bird"}


class TrimFileError(ValueError):
    """A trim-cycle file that cannot be read or does not describe a valid periodic orbit.

    Attributes
    ----------
    path : str
        The file.
    reason : str
        What is wrong with it.
    """

    def __init__(self, message, path=None, reason=None):
        super().__init__(message)
        self.path, self.reason = path, reason


#: A trim file is an ``.npz`` (zip, no pickles) whose archive comment seals it: ``_SEAL`` and the
#: SHA-256 (hex) of every byte before the comment, so any change of any byte — arrays, the JSON
#: header, zip metadata, the comment itself — is detected before anything is decompressed.
_SEAL = b"flapenv-trim sha256 "
_SEAL_LEN = len(_SEAL) + 64
_EOCD = 22  # bytes of the zip end-of-central-directory record without a comment


def params_record(params) -> dict:
    """The full parameter set of a frozen (possibly nested) dataclass as a JSON-able dict."""
    if not dataclasses.is_dataclass(params):
        raise TypeError(f"params must be a parameter dataclass, got {type(params).__name__}")
    return json.loads(json.dumps(dataclasses.asdict(params)))


_ARRAYS = ("t", "x", "stm", "multipliers", "eigenvectors", "period")


def _seal(npz: bytes) -> bytes:
    # np.savez writes no archive comment: the file ends with the EOCD record, whose last two
    # bytes are the comment length (covered by the digest like everything before the comment)
    if npz[-_EOCD:-_EOCD + 4] != b"PK\x05\x06" or npz[-2:] != b"\0\0":
        raise RuntimeError("unexpected zip layout from numpy.savez")
    body = npz[:-2] + _SEAL_LEN.to_bytes(2, "little")
    return body + _SEAL + hashlib.sha256(body).hexdigest().encode()


def _seal_problem(data: bytes) -> Optional[str]:
    """None if ``data`` is a sealed trim file whose digest matches, else what is wrong."""
    if len(data) < _SEAL_LEN + _EOCD:
        return f"truncated or not a trim file ({len(data)} bytes)"
    if data[-_SEAL_LEN:-64] != _SEAL:
        return ("no flapenv checksum seal at the end (truncated, damaged, or not written by "
                "TrimCycle.save)")
    if hashlib.sha256(data[:-_SEAL_LEN]).hexdigest().encode() != data[-64:]:
        return "file checksum mismatch (the file was modified or corrupted)"
    return None


def array_checksum(arrays: dict) -> str:
    """SHA-256 over the named arrays (dtype, shape and bytes, in a fixed order)."""
    h = hashlib.sha256()
    for k in _ARRAYS:
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class TrimCycle:
    """A periodic orbit on a uniform grid of ``N + 1`` nodes over one period (first = last).

    Attributes
    ----------
    name : str
        Flier name (``"hawkmoth"`` or ``"bird"``).
    period : float
        Period ``T`` [s].
    t : ndarray, shape (N + 1,)
        Node times from ``t0`` to ``t0 + T``.
    x : ndarray, shape (N + 1, n)
        States at the nodes.
    stm : ndarray, shape (N + 1, n, n)
        ``Φ(t_k, t0)``.
    inputs : dict of str -> float
        Trim inputs (model units: N·m, radians, metres, as the flier's ``input_names``).
    multipliers : ndarray, complex, shape (n,)
    eigenvectors : ndarray, complex, shape (n, n)
        Columns at ``t0``, unit norm, ordered like ``multipliers``.
    meta : dict
        How it was obtained: ``params`` (the full model parameters, :func:`params_record`),
        ``steps_per_period`` (the RK4 grid), solver settings, residual.
    """

    name: str
    period: float
    t: np.ndarray
    x: np.ndarray
    stm: np.ndarray
    inputs: dict
    multipliers: np.ndarray
    eigenvectors: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        """Number of distinct phase nodes ``N`` (the grid has ``N + 1`` points)."""
        return self.t.size - 1

    @property
    def exponents(self) -> np.ndarray:
        return (np.log(np.abs(self.multipliers)) + 1j * np.angle(self.multipliers)) / self.period

    @property
    def params(self) -> Optional[dict]:
        """The recorded model parameters (:func:`params_record`), or None for old files."""
        return self.meta.get("params")

    def floquet_basis(self) -> np.ndarray:
        """Periodic Floquet basis ``P(t_k) = Φ(t_k) V exp(−Λ (t_k − t0))``, shape (N + 1, n, n)."""
        tau = self.t - self.t[0]
        decay = np.exp(-self.exponents[None, :] * tau[:, None])
        return (self.stm @ self.eigenvectors) * decay[:, None, :]

    def _arrays(self) -> dict:
        return dict(t=self.t, x=self.x, stm=self.stm, multipliers=self.multipliers,
                    eigenvectors=self.eigenvectors, period=np.float64(self.period))

    def to_bytes(self) -> bytes:
        """The sealed ``.npz`` bytes of this cycle (what :meth:`save` writes)."""
        arrays = self._arrays()
        header = {"name": self.name, "inputs": self.inputs, "meta": self.meta,
                  "checksum": array_checksum(arrays)}
        buf = io.BytesIO()
        np.savez_compressed(buf, header=dumps(header, indent=None), **arrays)
        return _seal(buf.getvalue())

    def save(self, path) -> Path:
        """Write a sealed ``.npz`` (no pickle; a SHA-256 of the whole file in its zip comment,
        a checksum of the arrays in its header) atomically: through a uniquely named temporary
        file and a replace, so readers and concurrent writers never see a partial file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, self.to_bytes())
        return path

    @classmethod
    def load(cls, path, *, regenerate: str = REGENERATE) -> "TrimCycle":
        """Load and validate a trim file; every failure (missing, unreadable, any corrupted byte,
        inconsistent content) is a :class:`TrimFileError` naming the file, what is wrong and how
        to regenerate it."""
        path = Path(path)
        try:
            data = path.read_bytes()  # one read: a concurrent replace gives the old or the new file
        except FileNotFoundError:
            raise _fail(path, "not found", regenerate) from None
        except OSError as e:
            raise _fail(path, f"unreadable ({type(e).__name__}: {e})", regenerate) from None
        return cls.from_bytes(data, source=path, regenerate=regenerate)

    @classmethod
    def from_bytes(cls, data: bytes, *, source="<bytes>", regenerate: str = REGENERATE) -> "TrimCycle":
        """:meth:`load` from the file's bytes (``source`` names them in errors)."""

        def fail(why):
            return _fail(source, why, regenerate)

        problem = _seal_problem(bytes(data))
        if problem:
            raise fail(problem)
        # sealed by TrimCycle.save, so only a hand-made file gets past here malformed: whatever
        # numpy, zipfile or zlib raise on it is reported as a trim-file error
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as d:
                missing = [k for k in _ARRAYS + ("header",) if k not in d.files]
                if missing:
                    raise fail(f"missing arrays {missing}")
                arrays = {k: d[k] for k in _ARRAYS}
                head = json.loads(str(d["header"]))
        except TrimFileError:
            raise
        except Exception as e:
            raise fail(f"unreadable ({type(e).__name__}: {e})") from None
        if not isinstance(head, dict) or not {"name", "inputs", "meta"} <= set(head):
            raise fail("header lacks name/inputs/meta")
        want = head.get("checksum")
        if want is None:
            raise fail("no checksum recorded")
        try:
            if array_checksum(arrays) != want:
                raise fail("checksum mismatch (the arrays were modified or corrupted)")
            if not isinstance(head["inputs"], dict) or not isinstance(head["meta"], dict):
                raise fail("header inputs/meta must be objects")
            tc = cls(name=str(head["name"]), period=float(arrays["period"]), t=arrays["t"], x=arrays["x"],
                     stm=arrays["stm"], inputs=dict(head["inputs"]), multipliers=arrays["multipliers"],
                     eigenvectors=arrays["eigenvectors"], meta=dict(head["meta"]))
            problem = tc.validate()
        except TrimFileError:
            raise
        except Exception as e:
            raise fail(f"invalid content ({type(e).__name__}: {e})") from None
        if problem:
            raise fail(problem)
        return tc

    def validate(self) -> Optional[str]:
        """None if the cycle is consistent, else what is wrong (shapes, finiteness, period,
        periodicity, multipliers = eigenvalues of the monodromy)."""
        t, x, stm = np.asarray(self.t), np.asarray(self.x), np.asarray(self.stm)
        if not (np.isfinite(self.period) and self.period > 0):
            return f"period must be finite and > 0, got {self.period!r}"
        if t.ndim != 1 or t.size < 3:
            return f"t must be 1-d with >= 3 nodes, got shape {t.shape}"
        n_pts = t.size
        if x.ndim != 2 or x.shape[0] != n_pts:
            return f"x must have shape ({n_pts}, n), got {x.shape}"
        n = x.shape[1]
        if stm.shape != (n_pts, n, n):
            return f"stm must have shape ({n_pts}, {n}, {n}), got {stm.shape}"
        if np.shape(self.multipliers) != (n,) or np.shape(self.eigenvectors) != (n, n):
            return "multipliers/eigenvectors have the wrong shapes"
        for k, a in (("t", t), ("x", x), ("stm", stm), ("multipliers", self.multipliers),
                     ("eigenvectors", self.eigenvectors)):
            if not np.all(np.isfinite(a)):
                return f"{k} contains non-finite values"
        dt = np.diff(t)
        if not (np.all(dt > 0) and abs((t[-1] - t[0]) - self.period) <= 1e-9 * self.period
                and np.max(np.abs(dt - dt.mean())) <= 1e-9 * dt.mean()):
            return "t must be a uniform increasing grid over exactly one period"
        scale = np.max(np.abs(x), axis=0) + 1e-12
        res = float(np.max(np.abs(x[-1] - x[0]) / scale))
        if res > PERIODICITY_TOL:
            return f"not periodic: |x(T) - x(0)|/max|x| = {res:.2e} > {PERIODICITY_TOL:g}"
        mu = np.sort_complex(np.linalg.eigvals(stm[-1]))
        if np.max(np.abs(mu - np.sort_complex(np.asarray(self.multipliers)))) > 1e-8 * max(1.0, np.abs(mu).max()):
            return "multipliers are not the eigenvalues of the recorded monodromy stm[-1]"
        if not isinstance(self.inputs, dict) or not all(
                isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                and np.isfinite(float(v)) for v in self.inputs.values()):
            return "inputs must be a dict of finite numbers"
        return None

    @classmethod
    def from_shooting(cls, name, res, inputs, meta=None, n_nodes: Optional[int] = None) -> "TrimCycle":
        """Build from a converged :class:`analysis.ShootingResult` (its RK4 grid is kept)."""
        if not res.success:
            raise ValueError(f"shooting did not converge: {res.message}")
        fl = res.floquet
        m = dict(meta or {})
        m.update(residual=float(res.residual_history[-1]), iterations=int(res.nit),
                 n_segments=int(res.n_segments), steps_per_period=int(res.steps_per_period))
        t, x, stm = res.t, res.x, res.stm
        if n_nodes is not None and n_nodes != t.size - 1:
            raise ValueError(f"the shooting grid has {t.size - 1} nodes, not {n_nodes}")
        return cls(name, float(res.T), t.copy(), x.copy(), stm.copy(), dict(inputs),
                   fl.multipliers.copy(), fl.eigenvectors.copy(), m)


def _fail(path, why, regenerate) -> TrimFileError:
    return TrimFileError(f"trim file {path}: {why}; regenerate it with `{regenerate}`", str(path), why)


def load_trim(name: str) -> TrimCycle:
    """Load a shipped trim cycle by name (:data:`SHIPPED`: ``"hawkmoth"``, ``"bird"``,
    ``"bird_climb"``, ``"bird_descend"``), validated."""
    if name not in SHIPPED:
        raise ValueError(f"name must be one of {tuple(SHIPPED)}, got {name!r}")
    return TrimCycle.load(DATA_DIR / f"{name}_trim.npz", regenerate=f"{REGENERATE} {name}")


def summary(name: str, tc: TrimCycle) -> str:
    """One line: period, grid, inputs and multipliers of a cycle (what the command lines print)."""
    mu = ", ".join(f"{m.real:.4f}{m.imag:+.4f}j" for m in tc.multipliers)
    return f"{name}: T = {tc.period:.6g} s, {tc.n_nodes} steps, inputs {tc.inputs}, multipliers [{mu}]"


def cycle_names_parser(prog: str, description: str, names):
    """The argument parser of the cycle command lines: positional cycle ``names`` (default all)."""
    import argparse

    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("names", nargs="*", metavar="name", help=f"any of {', '.join(names)} (default: all)")
    return ap


def parse_cycle_names(ap, names, argv=None):
    """Parse ``argv`` with ``ap``; a usage error (exit 2) for an unknown cycle name."""
    args = ap.parse_args(argv)
    bad = [n for n in args.names if n not in names]
    if bad:
        ap.error(f"unknown cycle(s) {bad}; choose from {sorted(names)}")
    args.names = args.names or list(names)
    return args


def main(argv=None):
    ap = cycle_names_parser("python -m flapenv.cycles", f"Show the shipped trim cycles (regenerate: `{REGENERATE}`).",
                            SHIPPED)
    for name in parse_cycle_names(ap, SHIPPED, argv).names:
        print(summary(name, load_trim(name)))


if __name__ == "__main__":
    main()
