"""``python -m controllers.evaluate``: the evaluation command
(:func:`controllers.benchmark.evaluate.main`; ``--help`` for the options).

The library names that lived here are in :mod:`controllers.benchmark.evaluate` (deprecated
aliases below).
"""

import sys

from flapenv.registry import TASKS as _TASKS

from ._deprecated import forward, names_of
from .benchmark import evaluate as _new
from .benchmark.evaluate import main
from .designs.linear import task_weights as _task_weights

_NAMES = {**names_of(_new, ["evaluate_controller", "wilson_interval", "t_interval", "pool_runs", "load_agent",
                            "default_agents", "classical_designs", "summary_table", "SCENARIOS", "CONTROLLERS",
                            "POOLED", "CONSTRAINT_KEYS"]),
          "ALIASES": ({a: s.id for a, s in _TASKS.items()}, "flapenv.registry.TASKS"),
          "FLIER": ({a: s.flier for a, s in _TASKS.items()}, "flapenv.registry.TASKS[alias].flier"),
          "lqr_weights": (_task_weights, "controllers.designs.linear.task_weights")}
__all__ = ["main"]
__getattr__ = forward(__name__, _NAMES)

if __name__ == "__main__":
    sys.exit(main())
