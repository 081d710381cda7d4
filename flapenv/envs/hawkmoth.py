"""Old module path (the task names stay importable here): the hawkmoth's runtime tasks are :mod:`flapenv.envs.tasks.hawkmoth`,
its declarations :data:`flapenv.registry.FLIERS`/:data:`~flapenv.registry.TASKS`, and the env
classes :class:`~flapenv.envs.FlierEnv`/:class:`~flapenv.envs.FlierVectorEnv` (the old
``Hawkmoth*Env`` names here are deprecated aliases)."""

from ._deprecated import OLD_NAMES, module_getattr
from .tasks.hawkmoth import *  # noqa: F401,F403
from .tasks.hawkmoth import __all__ as _TASK_NAMES

_OLD = tuple(n for n in OLD_NAMES if n.startswith("Hawkmoth"))
__all__ = list(_TASK_NAMES)
__getattr__ = module_getattr(__name__, _OLD)
