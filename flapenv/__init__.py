"""flapenv: Gymnasium environments and a control testbed for flapping flight.

``import flapenv`` registers the environments (Gymnasium 1.x does not auto-load plugins)::

    import gymnasium as gym
    import flapenv  # noqa: F401  (registers the "flapenv/..." ids)
    env = gym.make("flapenv/HawkmothHover-v0")
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

HAWKMOTH_ID = "flapenv/HawkmothHover-v0"
BIRD_ID = "flapenv/BirdFlight-v0"


def _register():
    if HAWKMOTH_ID not in registry:
        register(
            id=HAWKMOTH_ID,
            entry_point="flapenv.envs.hawkmoth:HawkmothHoverEnv",
            vector_entry_point="flapenv.envs.hawkmoth:HawkmothHoverVectorEnv",
            max_episode_steps=160,  # 40 wingbeats at 4 decisions per wingbeat
            # return of a stabilising policy: Floquet-LQR and the default PPO run score ≈ 159/160
            reward_threshold=150.0,
        )
    if BIRD_ID not in registry:
        register(
            id=BIRD_ID,
            entry_point="flapenv.envs.bird:BirdFlightEnv",
            vector_entry_point="flapenv.envs.bird:BirdFlightVectorEnv",
            max_episode_steps=80,  # 40 wingbeats (10 s) at 2 decisions per wingbeat
            reward_threshold=75.0,  # Floquet-LQR and PPO score ≈ 79/80
        )


_register()
