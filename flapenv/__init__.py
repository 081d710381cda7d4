"""flapenv: Gymnasium environments and a control testbed for flapping flight.

``import flapenv`` registers the environments (Gymnasium 1.x does not auto-load plugins)::

    import gymnasium as gym
    import flapenv  # noqa: F401  (registers the "flapenv/..." ids)
    env = gym.make("flapenv/HawkmothHover-v0")

Every id is one declaration of :data:`flapenv.registry.TASKS`, registered with
``kwargs={"task": alias}`` on the two env classes :class:`flapenv.envs.FlierEnv` and
:class:`flapenv.envs.FlierVectorEnv`; ``print(flapenv.manual("flapenv/BirdClimb-v0"))`` shows
a task's manual.
"""

from gymnasium.envs.registration import register, registry as _gym_registry

from . import registry

__version__ = "0.1.0"

#: every registered id, the two regulation tasks first
ENV_IDS = registry.ENV_IDS
HAWKMOTH_ID = registry.TASKS["hawkmoth"].id
BIRD_ID = registry.TASKS["bird"].id
HAWKMOTH_ALTITUDE_ID = registry.TASKS["hawkmoth_altitude"].id
HAWKMOTH_GUSTS_ID = registry.TASKS["hawkmoth_gusts"].id
BIRD_CLIMB_ID = registry.TASKS["bird_climb"].id
BIRD_GUSTS_ID = registry.TASKS["bird_gusts"].id
BIRD_DESCEND_ID = registry.TASKS["bird_descend"].id


def manual(name: str) -> str:
    """The manual of a registered task (alias or id), rendered from its declaration."""
    from .envs.manual import manual as render  # the envs load lazily: ``import flapenv`` stays light

    return render(name)


def _register():
    for spec in registry.TASKS.values():
        if spec.id not in _gym_registry:
            register(id=spec.id, entry_point="flapenv.envs.scalar:FlierEnv",
                     vector_entry_point="flapenv.envs.vector:FlierVectorEnv",
                     max_episode_steps=spec.max_episode_steps, reward_threshold=spec.reward_threshold,
                     kwargs={"task": spec.alias})


_register()
