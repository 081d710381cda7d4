"""``python -m controllers.evaluate``: the evaluation command
(:func:`controllers.benchmark.evaluate.main`; ``--help`` for the options).

The library names that lived here are in :mod:`controllers.benchmark.evaluate` (deprecated
aliases below).
"""

import sys

from flapenv.envs.control import ControlModel as _ControlModel
from flapenv.registry import TASKS as _TASKS

from . import cli as _cli
from ._deprecated import forward, names_of
from .benchmark import evaluate as _new
from .benchmark.evaluate import main
from .designs.linear import task_weights as _task_weights


def _classical_designs(alias, task, D, r_scale=None, multipliers=True):
    """The earlier signature: ``(alias, task, D)`` instead of a ControlModel."""
    return _new.classical_designs(_ControlModel.from_task(task, D, alias), r_scale=r_scale, multipliers=multipliers)


_NAMES = {**names_of(_new, ["evaluate_controller", "wilson_interval", "t_interval", "pool_runs", "load_agent",
                            "default_agents", "summary_table", "SCENARIOS", "CONTROLLERS",
                            "POOLED", "CONSTRAINT_KEYS"]),
          "ALIASES": ({a: s.id for a, s in _TASKS.items()}, "flapenv.registry.TASKS"),
          "FLIER": ({a: s.flier for a, s in _TASKS.items()}, "flapenv.registry.TASKS[alias].flier"),
          "lqr_weights": (_task_weights, "controllers.designs.linear.task_weights"),
          "classical_designs": (_classical_designs, "controllers.benchmark.evaluate.classical_designs(model)")}
__all__ = ["main"]
__getattr__ = forward(__name__, _NAMES)

if __name__ == "__main__":
    sys.exit(_cli.run(main, prog="python -m controllers.evaluate"))
