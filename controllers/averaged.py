"""Deprecated path: the averaged LQR is :mod:`controllers.designs.averaged`, the averaged models
:meth:`flapenv.envs.control.ControlModel.averaged_model`, the gain sweep
:mod:`controllers.benchmark.gain_sweep`."""

from ._deprecated import forward, names_of
from .benchmark import gain_sweep as _sweep
from .designs import averaged as _new


def _alias_of(task) -> str:
    """The flier name (``"hawkmoth"`` / ``"bird"``) of a task."""
    return task.flier.name


_NAMES = {**names_of(_new, ["AveragedModel", "hawkmoth_averaged", "bird_averaged", "AveragedSetting",
                            "AVERAGED_DLQR_SETTINGS", "averaged_model", "averaged_design", "input_prediction_error"]),
          **names_of(_sweep, ["averaged_gain_sweep", "plot_gain_sweep"]),
          "alias_of": (_alias_of, "flapenv.envs.control.ControlModel.flier_name")}
__all__ = list(_NAMES)
__getattr__ = forward(__name__, _NAMES)
