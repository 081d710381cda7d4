"""Controllers for the flier environments: averaged LQR, Floquet-LQR on the cycle map, PPO.

Every controller is a policy with the interface of a stable-baselines3 model,
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``, so one
evaluation function (:mod:`controllers.evaluate`) serves all of them.
"""
