"""Controllers for the flier environments, in layers (each imports only those above it):

* :mod:`controllers.designs` — classical designs from a
  :class:`~flapenv.envs.control.ControlModel`: averaged LQR (discrete, on the zero-order-held
  averaged model), Floquet-LQR on the cycle map, integral action (LQI), constrained periodic MPC;
* :mod:`controllers.policies` — the policies that run them on env observations;
* :mod:`controllers.registry` — the controllers declared once (name → design → policy, kind,
  supported fliers), read by the evaluator, the sweep and the video tool;
* :mod:`controllers.agents` — reinforcement learning with stable-baselines3 (PPO, SAC, TD3):
  tuned configurations, the training of ``train.py``, saved runs, :class:`SB3Policy`;
* :mod:`controllers.benchmark` — seeded episodes and their statistics, the evaluation command
  (``python -m controllers.evaluate``), the averaged LQR's gain sweep, sweeps of many seeds,
  methods and envs as Ray Tune trials (``python -m controllers.sweep``), side-by-side videos
  (``python -m controllers.video``);
* :mod:`controllers.cli` — the one command-line vocabulary of these tools.

Every controller is a policy with the interface of a stable-baselines3 model,
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``, so one
evaluation function (:func:`controllers.benchmark.episodes.evaluate_controller`) serves all of
them.
"""
