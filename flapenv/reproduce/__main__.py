"""``python -m flapenv.reproduce {hawkmoth,bird,all,averaging-vs-floquet} [--json PATH] [--figures DIR]``."""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from flapenv.checks import writable_path
from flapenv.jsonio import write_json

from .common import format_table

MODELS = {"hawkmoth": "flapenv.reproduce.hawkmoth", "bird": "flapenv.reproduce.bird"}
#: studies beyond the papers (not part of ``all``)
STUDIES = {"averaging-vs-floquet": "flapenv.reproduce.averaging"}


def _output(directory):
    """argparse ``type`` of an output location, checked writable while parsing (before the
    reproduction runs)."""

    def conv(text):
        try:
            return writable_path(text, directory=directory)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return conv


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m flapenv.reproduce", description=__doc__)
    ap.add_argument("model", choices=[*MODELS, *STUDIES, "all"],
                    help="which paper to reproduce (all: both), or a study")
    ap.add_argument("--json", type=_output(False), metavar="PATH", help="write the numbers as JSON")
    ap.add_argument("--figures", type=_output(True), metavar="DIR", help="write the paper's figures as PNGs")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    names = list(MODELS) if args.model == "all" else [args.model]
    out = {}
    failed = False
    for name in names:
        mod = importlib.import_module({**MODELS, **STUDIES}[name])
        t0 = time.perf_counter()
        rows, data = mod.run(figures_dir=args.figures, progress=not args.no_progress)
        data["seconds_total"] = time.perf_counter() - t0
        print(format_table(f"{name}: paper vs ours", rows))
        print(f"\n({name}: {data['seconds_total']:.1f} s)\n")
        data["table"] = [r.as_dict() for r in rows]
        out[name] = data
        failed |= any(r.passed is False for r in rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_json(args.json, out[names[0]] if len(names) == 1 else out)
        print(f"wrote {args.json}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
