"""Shared pieces of the paper-reproduction reports: comparison rows, tables, JSON encoding."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from flapenv.jsonio import jsonable  # the one JSON convention (re-exported for the reports)

__all__ = ["Row", "format_table", "jsonable", "rel_diff"]


def rel_diff(ours, paper) -> Optional[float]:
    """|ours − paper| / |paper| (complex-aware); None when the paper value is zero or absent."""
    if paper is None or ours is None:
        return None
    p, o = complex(paper), complex(ours)
    if p == 0:
        return None
    return abs(o - p) / abs(p)


@dataclass
class Row:
    """One compared quantity: the paper's value, ours, and a note (tolerance, gauge, caveat).

    ``printed``: optionally the same quantity for the parameter set that reproduces the paper's
    printed numbers (a third column; absent from the dict and the table when None)."""

    quantity: str
    paper: Any
    ours: Any
    note: str = ""
    passed: Optional[bool] = None
    printed: Any = None

    @property
    def rel(self):
        try:
            return rel_diff(self.ours, self.paper)
        except (TypeError, ValueError):
            return None

    @property
    def printed_rel(self):
        try:
            return rel_diff(self.printed, self.paper)
        except (TypeError, ValueError):
            return None

    def as_dict(self):
        out = {"quantity": self.quantity, "paper": jsonable(self.paper), "ours": jsonable(self.ours),
               "rel_diff": self.rel, "note": self.note, "passed": self.passed}
        if self.printed is not None:
            out.update(paper_as_printed=jsonable(self.printed), paper_as_printed_rel_diff=self.printed_rel)
        return out


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    if isinstance(v, (complex, np.complexfloating)):
        c = complex(v)
        return f"{c.real:.4g}{c.imag:+.4g}j" if c.imag else f"{c.real:.4g}"
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, float, np.integer, np.floating)):
        return f"{float(v):.5g}"
    return str(v)


def format_table(title: str, rows: Sequence[Row]) -> str:
    """A Markdown table: quantity | paper | ours | rel. diff | check | note, with the columns
    paper as printed | its rel. diff after "rel. diff" when any row has ``printed``."""
    third = any(r.printed is not None for r in rows)

    def rel_s(rel):
        return "—" if rel is None or not math.isfinite(rel) else f"{rel:.2%}"

    head = "| quantity | paper | ours | rel. diff | " + ("paper as printed | rel. diff | " if third else "")
    out = [f"### {title}", "", head + "check | note |", "|---|---|---|---|" + ("---|---|" if third else "") + "---|---|"]
    for r in rows:
        chk = "—" if r.passed is None else ("pass" if r.passed else "FAIL")
        mid = f"{_fmt(r.printed)} | {rel_s(r.printed_rel)} | " if third else ""
        out.append(f"| {r.quantity} | {_fmt(r.paper)} | {_fmt(r.ours)} | {rel_s(r.rel)} | {mid}{chk} | {r.note} |")
    return "\n".join(out)
