"""PPO on the hovering hawkmoth in one file, CleanRL style: torch and Gymnasium's own vector
wrappers only (no stable-baselines3, no flapenv adapter).

    python examples/cleanrl_ppo.py --total-timesteps 300000

The settings that decide success on these envs (the others are CleanRL's
``ppo_continuous_action`` defaults):

* ``gamma = 0.98``: a horizon of about 50 decisions, 12 wingbeats, several e-folds of the
  hover cycle's unstable mode; CleanRL's 0.99 learns far more slowly here.
* initial actor ``logstd = -1.5`` (exploration std 0.22): exploration noise is itself a
  disturbance of an unstable flier; CleanRL's 0 (std 1) saturates the actuators.
* observation and reward normalisation (``NormalizeObservation``, ``NormalizeReward``).
* ``torch.set_num_threads(1)``: the networks are tiny; on a few shared cores torch's thread
  pool costs more than it saves.

The native vector env is made with ``autoreset_mode="next_step"``, Gymnasium's convention that
every ``gymnasium.wrappers.vector`` wrapper expects. At the end the deterministic policy (the
actor's mean) flies ``--eval-episodes`` seeded episodes with the training's frozen observation
statistics, and the success rate (``info["is_success"]`` at the episode's end: within the
success radius of the hover cycle after 40 wingbeats) is printed.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from gymnasium.wrappers import vector as vw

import flapenv  # noqa: F401  (registers the flapenv ids)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env-id", default="flapenv/HawkmothHover-v0")
    p.add_argument("--total-timesteps", type=int, default=300_000)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--num-steps", type=int, default=256, help="rollout length per env (batch = num-envs × num-steps)")
    p.add_argument("--num-minibatches", type=int, default=4)
    p.add_argument("--update-epochs", type=int, default=10)
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--log-std-init", type=float, default=-1.5)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.total_timesteps < 1 or args.num_envs < 1 or args.num_steps < 1 or args.eval_episodes < 1:
        p.error("--total-timesteps, --num-envs, --num-steps and --eval-episodes must be >= 1")
    return args


def make_envs(env_id, num_envs, gamma):
    """The native vector env with Gymnasium's vector wrappers, as CleanRL wraps its envs, and
    the observation normaliser (its statistics are the policy's input scaling)."""
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode="next_step")
    envs = vw.RecordEpisodeStatistics(envs)
    envs = vw.ClipAction(envs)
    envs = norm = vw.NormalizeObservation(envs)
    envs = vw.TransformObservation(envs, lambda o: np.clip(o, -10, 10))
    envs = vw.NormalizeReward(envs, gamma=gamma)
    envs = vw.TransformReward(envs, lambda r: np.clip(r, -10, 10))
    return envs, norm


def layer(n_in, n_out, std=np.sqrt(2)):
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, n_obs, n_act, log_std_init):
        super().__init__()
        self.critic = nn.Sequential(layer(n_obs, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(layer(n_obs, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                        layer(64, n_act, 0.01))
        self.actor_logstd = nn.Parameter(torch.full((1, n_act), float(log_std_init)))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        mean = self.actor_mean(x)
        dist = torch.distributions.Normal(mean, torch.exp(self.actor_logstd.expand_as(mean)))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.critic(x)


def train(args):
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    envs, norm = make_envs(args.env_id, args.num_envs, args.gamma)
    n_obs = envs.single_observation_space.shape[0]
    n_act = envs.single_action_space.shape[0]
    agent = Agent(n_obs, n_act, args.log_std_init)
    opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    N, T = args.num_envs, args.num_steps
    minibatch = max(1, N * T // args.num_minibatches)
    iterations = max(1, args.total_timesteps // (N * T))
    obs_b = torch.zeros((T, N, n_obs))
    act_b = torch.zeros((T, N, n_act))
    logp_b, rew_b, done_b, val_b, valid_b = (torch.zeros((T, N)) for _ in range(5))

    obs, _ = envs.reset(seed=args.seed)
    obs = torch.as_tensor(obs, dtype=torch.float32)
    done = torch.zeros(N)
    steps, t0, returns = 0, time.time(), []
    for it in range(1, iterations + 1):
        opt.param_groups[0]["lr"] = args.learning_rate * (1.0 - (it - 1.0) / iterations)
        for t in range(T):
            # next-step autoreset: the step after an episode's last one only resets that member
            # (its action is ignored, its reward 0): not a transition to learn from
            obs_b[t], done_b[t], valid_b[t] = obs, done, 1.0 - done
            with torch.no_grad():
                action, logp, _, value = agent.get_action_and_value(obs)
            act_b[t], logp_b[t], val_b[t] = action, logp, value.flatten()
            obs, reward, term, trunc, info = envs.step(action.numpy())
            steps += N
            obs = torch.as_tensor(obs, dtype=torch.float32)
            reward = torch.as_tensor(reward, dtype=torch.float32)
            cut = torch.as_tensor(trunc & ~term)
            if cut.any():  # a time limit is not a failure: bootstrap from the last observation
                with torch.no_grad():
                    reward[cut] += args.gamma * agent.get_value(obs[cut]).flatten()
            rew_b[t] = reward
            done = torch.as_tensor(np.logical_or(term, trunc), dtype=torch.float32)
            if "episode" in info:
                returns += list(info["episode"]["r"][info["_episode"]])
        # generalised advantage estimation (the bootstrap stops at an episode's last step)
        with torch.no_grad():
            next_value = agent.get_value(obs).flatten()
            adv = torch.zeros_like(rew_b)
            last = 0.0
            for t in reversed(range(T)):
                nonterminal = 1.0 - (done if t == T - 1 else done_b[t + 1])
                nv = next_value if t == T - 1 else val_b[t + 1]
                delta = rew_b[t] + args.gamma * nv * nonterminal - val_b[t]
                adv[t] = last = delta + args.gamma * args.gae_lambda * nonterminal * last
            ret = adv + val_b
        b_obs, b_act = obs_b.reshape(-1, n_obs), act_b.reshape(-1, n_act)
        keep = valid_b.reshape(-1) > 0
        b_obs, b_act = b_obs[keep], b_act[keep]
        b_logp, b_adv, b_ret = logp_b.reshape(-1)[keep], adv.reshape(-1)[keep], ret.reshape(-1)[keep]
        n = b_obs.shape[0]
        for _ in range(args.update_epochs):
            perm = torch.randperm(n)
            for s in range(0, n, minibatch):
                mb = perm[s:s + minibatch]
                _, logp, entropy, value = agent.get_action_and_value(b_obs[mb], b_act[mb])
                ratio = torch.exp(logp - b_logp[mb])
                a = b_adv[mb]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg_loss = torch.max(-a * ratio, -a * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()
                v_loss = 0.5 * ((value.flatten() - b_ret[mb]) ** 2).mean()
                loss = pg_loss + args.vf_coef * v_loss
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                opt.step()
        if it % 10 == 0 or it == iterations:
            recent = np.mean(returns[-50:]) if returns else float("nan")
            print(f"steps {steps:,}  return (last 50 episodes) {recent:.1f}  {steps / (time.time() - t0):.0f} steps/s",
                  flush=True)
    envs.close()
    return agent, norm.obs_rms, steps, time.time() - t0


def evaluate(agent, obs_rms, env_id, episodes, seed):
    """Success rate of the deterministic policy over ``episodes`` seeded episodes (one per member
    of a fresh vector env, the training's observation statistics frozen)."""
    envs = vw.NormalizeObservation(gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                                                autoreset_mode="next_step"))
    envs.obs_rms = obs_rms
    envs.update_running_mean = False
    obs, _ = envs.reset(seed=seed)
    success = np.zeros(episodes, bool)
    finished = np.zeros(episodes, bool)
    while not finished.all():
        with torch.no_grad():
            action = agent.actor_mean(torch.as_tensor(np.clip(obs, -10, 10), dtype=torch.float32)).numpy()
        obs, _, term, trunc, info = envs.step(np.clip(action, -1, 1))
        done = (term | trunc) & ~finished
        success |= done & info["is_success"]
        finished |= done
    envs.close()
    return float(success.mean())


def main(argv=None):
    args = parse_args(argv)
    agent, obs_rms, steps, wall = train(args)
    rate = evaluate(agent, obs_rms, args.env_id, args.eval_episodes, seed=10_000 + args.seed)
    print(f"trained {steps:,} steps in {wall:.0f} s; success rate {rate:.0%} over {args.eval_episodes} "
          f"seeded episodes")
    return rate


if __name__ == "__main__":
    main()
