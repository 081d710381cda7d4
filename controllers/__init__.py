"""Controllers for the flier environments.

Classical designs about the trim cycle — the averaged LQR (designed in discrete time on the
zero-order-held averaged model, :mod:`controllers.averaged`), the Floquet-LQR on the cycle map
(:mod:`controllers.linear`), integral action (:mod:`controllers.lqi`) and constrained periodic
MPC (:mod:`controllers.mpc`) — and reinforcement learning with stable-baselines3 (PPO, SAC, TD3:
:mod:`controllers.rl`, trained by ``train.py``, whose code is :mod:`controllers.training`), and
sweeps of many seeds, methods and envs as Ray Tune trials (:mod:`controllers.sweep`).

Every controller is a policy with the interface of a stable-baselines3 model,
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``, so one
evaluation function (:func:`controllers.evaluate.evaluate_controller`) serves all of them.
"""
