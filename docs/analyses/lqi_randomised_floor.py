"""Why the hawkmoth's LQIs stop near 70 % success under ±10 % mass and inertia.

    python docs/analyses/lqi_randomised_floor.py        # a few seconds

1. The LQIs on 100 seeded randomised episodes at the shipped authority (±5 % of U†) and at twice it.
   Doubling the authority removes the terminations but not the failures.
2. Their steady state on a 21 × 21 grid of mass × inertia scales in [0.9, 1.1], started on the
   trim cycle: which animals leave the envelope (the heave trim needs more than the action range),
   and which state carries the weighted distance of those that end outside the success radius.
"""

import gymnasium as gym
import numpy as np

import flapenv
from controllers.benchmark.episodes import evaluate_controller, steady_state_deviation
from controllers.benchmark.evaluate import SCENARIOS
from controllers.designs.lqi import lqi_design
from controllers.policies import LQIPolicy


def lqi_policies(action_fraction):
    model = gym.make(flapenv.HAWKMOTH_ID, action_fraction=action_fraction).unwrapped.control_model()
    return {k: LQIPolicy.from_design(lqi_design(model, k), model) for k in ("floquet", "averaged")}


for af in (0.05, 0.10):
    pols = lqi_policies(af)
    for kind, pol in pols.items():
        r = evaluate_controller(pol, flapenv.HAWKMOTH_ID, 100, seed=20_000,
                                env_kwargs=dict(SCENARIOS["randomized"]["hawkmoth"], action_fraction=af))
        print(f"authority ±{af:.0%} U†, {kind} LQI, randomised: success {r['success_rate']:.0%}, "
              f"terminated {r['terminated_rate']:.0%}, mean final distance {r['mean_final_deviation']:.2f}")

pols = lqi_policies(0.05)
model = gym.make(flapenv.HAWKMOTH_ID).unwrapped.control_model()
g = np.linspace(0.9, 1.1, 21)
M, I = np.meshgrid(g, g, indexing="ij")
r = steady_state_deviation(pols["floquet"], flapenv.HAWKMOTH_ID, mass_scale=M.ravel(), inertia_scale=I.ravel(),
                           n_wingbeats=40)
term = r["terminated"].reshape(M.shape)
print("Floquet LQI, terminated animals per mass scale:",
      {f"{m:.2f}": int(n) for m, n in zip(g, term.sum(axis=1)) if n})
pd = r["phase_deviation"]  # (cases, D, n): deviation at each decision phase, last 4 wingbeats
contrib = np.asarray(model.reward_weights) * (pd / np.asarray(model.state_scale)) ** 2
dist = np.sqrt(contrib.sum(-1))
out = (dist > 0.5) & np.isfinite(dist)
print(f"alive (animal, final phase) pairs outside the success radius: {out.sum() / np.isfinite(dist).sum():.0%}")
share = np.mean(contrib[out], axis=0) / np.mean(contrib[out].sum(-1))
print("share of their squared distance per state:",
      {n: f"{s:.0%}" for n, s in zip(model.state_names, share)})
