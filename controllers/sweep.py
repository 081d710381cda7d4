"""``python -m controllers.sweep``: the command of :mod:`controllers.benchmark.sweep` (its names
are importable from here too)."""

import sys

from controllers import cli
from controllers.benchmark.sweep import *  # noqa: F401,F403
from controllers.benchmark.sweep import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(cli.run(main, prog="python -m controllers.sweep"))
