"""The one JSON convention of flapenv's files and reports, and atomic file writes.

Strict JSON everywhere (``allow_nan=False``): numpy scalars and arrays become Python numbers and
lists, complex numbers ``[re, im]``, paths strings, and a non-finite float ``null`` (an
undefined value, never the ``NaN`` token that strict parsers refuse).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["jsonable", "dumps", "write_atomic", "write_json"]


def jsonable(v):
    """A JSON-ready copy of ``v`` (see the module doc for the rules)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (complex, np.complexfloating)):
        return [jsonable(float(v.real)), jsonable(float(v.imag))]
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, Path):
        return str(v)
    return v


def dumps(obj, *, indent=1, sort_keys=False) -> str:
    """Strict JSON text of ``obj`` after :func:`jsonable`."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False, sort_keys=sort_keys)


def write_atomic(path, data) -> None:
    """Write ``data`` (bytes or str) to ``path`` through a uniquely named temporary file in the
    same directory, flushed to disk, then ``os.replace``: readers and concurrent writers see
    the old file or a whole new one, never a part. On failure (e.g. a full disk) the old file
    is untouched and no temporary file is left behind."""
    path = Path(path)
    if isinstance(data, str):
        data = data.encode()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_json(path, obj, **kw) -> None:
    """:func:`dumps` ``obj`` and :func:`write_atomic` it to ``path``."""
    write_atomic(path, dumps(obj, **kw) + "\n")
