"""``python -m controllers.video``: the command of :mod:`controllers.benchmark.video` (its names
are importable from here too)."""

import sys

from controllers import cli
from controllers.benchmark.video import *  # noqa: F401,F403
from controllers.benchmark.video import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(cli.run(main, prog="python -m controllers.video"))
