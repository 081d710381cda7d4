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
# tasks beyond regulation (issue 12): altitude change, gust schedules, climb transition
HAWKMOTH_ALTITUDE_ID = "flapenv/HawkmothAltitude-v0"
HAWKMOTH_GUSTS_ID = "flapenv/HawkmothGusts-v0"
BIRD_CLIMB_ID = "flapenv/BirdClimb-v0"
BIRD_GUSTS_ID = "flapenv/BirdGusts-v0"
#: every registered id, the two regulation tasks first
ENV_IDS = (HAWKMOTH_ID, BIRD_ID, HAWKMOTH_ALTITUDE_ID, HAWKMOTH_GUSTS_ID, BIRD_CLIMB_ID, BIRD_GUSTS_ID)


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
    for env_id, module, cls, steps, threshold in _TASKS:
        if env_id not in registry:
            register(id=env_id, entry_point=f"flapenv.envs.{module}:{cls}Env",
                     vector_entry_point=f"flapenv.envs.{module}:{cls}VectorEnv",
                     max_episode_steps=steps, reward_threshold=threshold)


#: (id, module, class stem, max_episode_steps, reward_threshold) of the tasks beyond regulation;
#: episodes as long as their flier's regulation task (40 wingbeats); thresholds about the 5th
#: percentile of the return of the Floquet-LQR designed for the task over 100 seeded episodes
#: (its mean returns 142.6, 148.6, 76.7, 68.5; open loop 1.2, 7.1, 3.0, 4.0; tests/test_tasks.py)
_TASKS = (
    (HAWKMOTH_ALTITUDE_ID, "hawkmoth", "HawkmothAltitude", 160, 135.0),
    (HAWKMOTH_GUSTS_ID, "hawkmoth", "HawkmothGusts", 160, 145.0),
    (BIRD_CLIMB_ID, "bird", "BirdClimb", 80, 73.0),
    (BIRD_GUSTS_ID, "bird", "BirdGusts", 80, 64.0),
)


_register()
