"""AIRL (Fu et al. 2018) with PPO on delayed observations: the paper's on-policy baseline.

The policy acts on s_{t-D} in the delayed environment. After every PPO rollout: discriminator steps
on expert transitions (s_{t-D}, a_t, s_{t-D+1}) from the dataset against the rollout's, with the
shared discriminator in its shaped form, logit f(s, a, s') - log pi(a|s) with
f = g(s, a) + gamma (1 - done) h(s') - h(s) (imitation's BasicShapedRewardNet sizes: g 32, h 32-32),
no gradient penalty; then the rollout's rewards log D - log(1 - D) = f - log pi, recomputed with
the discriminator frozen, scaled by the running std of the discounted return; then a PPO update.
Budget: 10x the off-policy methods' environment steps, as in the paper.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from idrl.data.loader import load_dataset
from idrl.data.samplers import DelayedSampler
from idrl.envs import task_spaces, train_steps
from idrl.experts.teacher import actor_spec
from idrl.policy import ActorPolicy, PolicySpec
from idrl.train.discriminator import Discriminator, DiscriminatorConfig
from idrl.train.loop import EnvStep, run_imitation, start_imitation
from idrl.train.ppo import PPO, PPOConfig, RunningMeanStd, gae

AIRL_DISC = DiscriminatorConfig(hidden=(32,), shaping=(32, 32), grad_penalty=0.0, entropy_weight=0.0)


@dataclass(frozen=True)
class AIRLConfig:
    """An AIRL run; saved as config.json, from which it can be repeated."""

    dataset: str
    n_traj: int | None = None
    steps: int | None = None  # None: 10x the task's off-policy budget (1M InvertedPendulum, 10M others)
    seed: int = 0
    eval_every: int = 50_000
    eval_episodes: int = 10
    checkpoint_every: int = 100_000
    threads: int = 1
    disc_updates: int = 16  # discriminator minibatch steps per rollout
    disc_batch: int = 256  # expert and rollout samples per discriminator step
    ppo: PPOConfig = field(default_factory=PPOConfig)
    disc: DiscriminatorConfig = AIRL_DISC

    def budget(self, env_id: str) -> int:
        """The environment steps it trains for on `env_id`, its default resolved."""
        return 10 * train_steps(env_id) if self.steps is None else self.steps


class AIRLAgent:
    """Collects PPO rollouts on s_{t-D}; after each: discriminator steps, fresh rewards, a PPO update."""

    def __init__(self, config: AIRLConfig, expert: DelayedSampler, spec: PolicySpec, steps: int) -> None:
        cfg = config.ppo
        self.config, self.expert, self.spec, self.steps = config, expert, spec, steps
        dim, act = spec.obs_dim, spec.act_dim
        self.ppo = PPO(dim, act, np.array(spec.action_low), np.array(spec.action_high), cfg)
        self.disc = Discriminator(dim, act, replace(config.disc, gamma=cfg.gamma))
        self.obs_rms, self.ret_rms = RunningMeanStd((dim,)), RunningMeanStd(())
        self.ret = 0.0  # the running discounted return that the reward scale follows
        n = cfg.num_steps
        self.buf = {
            "obs": np.zeros((n, dim), np.float32), "next_obs": np.zeros((n, dim), np.float32),
            "norm_obs": np.zeros((n, dim), np.float32),  # as the policy saw it (the statistics of then)
            "action": np.zeros((n, act), np.float32), "log_prob": np.zeros(n, np.float32),
            "terminated": np.zeros(n, np.float32), "end": np.zeros(n, np.float32),
        }  # fmt: skip
        self.filled = 0
        self._last: tuple[np.ndarray, float, np.ndarray] | None = None
        self._reset_obs: np.ndarray | None = None

    def _norm(self, obs: np.ndarray) -> torch.Tensor:
        clip = self.config.ppo.obs_clip
        return torch.as_tensor(
            np.clip((obs - self.obs_rms.mean) / self.obs_rms.std, -clip, clip), dtype=torch.float32
        )

    def begin_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self._reset_obs = obs  # counted at the first action: a resumed run calls this again

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator) -> np.ndarray:
        if self._reset_obs is not None:
            self.obs_rms.update(self._reset_obs[None])
            self._reset_obs = None
        x = self._norm(obs)
        with torch.no_grad():
            action, log_prob = self.ppo.actor.sample(x[None])
        self._last = (action[0].numpy(), float(log_prob[0]), x.numpy())
        return self._last[0]

    def observe(self, step: EnvStep) -> None:
        i = self.filled
        b = self.buf
        b["obs"][i], b["next_obs"][i], b["action"][i] = step.obs, step.next_obs, step.action
        b["log_prob"][i], b["norm_obs"][i] = self._last[1], self._last[2]
        b["terminated"][i], b["end"][i] = float(step.terminated), float(step.terminated or step.truncated)
        self.filled += 1
        self.obs_rms.update(step.next_obs[None])

    def update(self, step: int, rng: np.random.Generator) -> dict[str, float] | None:
        if self.filled < self.config.ppo.num_steps:
            return None
        self.filled = 0
        return self._update(step, rng)

    def _update(self, step: int, rng: np.random.Generator) -> dict[str, float]:
        cfg, b = self.config.ppo, self.buf
        raw = {k: torch.from_numpy(v) for k, v in b.items()}
        # The discriminator judges raw observations (its own scale, not the policy's running statistics)
        log_pi = self.ppo.actor.log_prob
        metrics: dict[str, float] = {}
        for _ in range(self.config.disc_updates):
            e = self.expert.sample(self.config.disc_batch)
            rows = torch.from_numpy(rng.integers(0, len(b["obs"]), self.config.disc_batch))
            with torch.no_grad():
                lp_e = log_pi(self._norm(e.obs.numpy()), e.action)
                lp_p = raw["log_prob"][rows]
            metrics = self.disc.update(
                (e.obs, e.action, lp_e, e.next_obs, e.terminated.float()),
                (raw["obs"][rows], raw["action"][rows], lp_p, raw["next_obs"][rows], raw["terminated"][rows]),
            )
        rewards = self.disc.reward(
            raw["obs"], raw["action"], raw["log_prob"], raw["next_obs"], raw["terminated"]
        )
        rewards = rewards.numpy().astype(np.float64)
        scaled = np.empty_like(rewards)
        for t, r in enumerate(rewards):  # NormalizeReward: scale by the std of the discounted return
            self.ret = self.ret * cfg.gamma + r
            self.ret_rms.update(np.array([self.ret]))
            scaled[t] = np.clip(r / self.ret_rms.std, -cfg.reward_clip, cfg.reward_clip)
            if b["end"][t]:
                self.ret = 0.0
        obs, next_obs = raw["norm_obs"], self._norm(b["next_obs"])
        with torch.no_grad():
            values = self.ppo.critic(obs).squeeze(-1).numpy()
            next_values = self.ppo.critic(next_obs).squeeze(-1).numpy()
        adv, ret = gae(scaled, values, next_values, b["terminated"], b["end"], cfg.gamma, cfg.gae_lambda)
        to = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
        metrics.update(self.ppo.update(obs, raw["action"], raw["log_prob"], to(adv), to(ret), to(values),
                                       progress=(step - cfg.num_steps) / self.steps, rng=rng))  # fmt: skip
        metrics["reward"] = float(rewards.mean())
        return metrics

    def policy(self) -> ActorPolicy:
        spec = replace(self.spec, obs_mean=tuple(self.obs_rms.mean.tolist()), obs_std=tuple(self.obs_rms.std.tolist()),
                       obs_clip=self.config.ppo.obs_clip)  # fmt: skip
        return ActorPolicy(spec, copy.deepcopy(self.ppo.actor))

    def state_dict(self) -> dict[str, object]:
        return {
            "ppo": self.ppo.state_dict(), "ppo_optim": self.ppo.opt.state_dict(), "disc": self.disc.state_dict(),
            "disc_optim": self.disc.opt.state_dict(), "obs_rms": self.obs_rms.state_dict(),
            "ret_rms": self.ret_rms.state_dict(), "ret": float(self.ret), "filled": self.filled,
            "buf": {k: torch.from_numpy(v.copy()) for k, v in self.buf.items()},
            "expert_rng": self.expert.rng.bit_generator.state,
        }  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ppo.load_state_dict(state["ppo"])
        self.ppo.opt.load_state_dict(state["ppo_optim"])
        self.disc.load_state_dict(state["disc"])
        self.disc.opt.load_state_dict(state["disc_optim"])
        self.obs_rms.load_state_dict(state["obs_rms"])
        self.ret_rms.load_state_dict(state["ret_rms"])
        self.ret, self.filled = float(state["ret"]), int(state["filled"])
        for k, v in state["buf"].items():
            self.buf[k][:] = v.numpy()
        self.expert.rng.bit_generator.state = state["expert_rng"]


def train_airl(config: AIRLConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) AIRL on `config.dataset` in `run_dir`; returns result.json's content."""
    data = load_dataset(config.dataset)
    meta = data.meta
    steps = config.budget(meta.env_id)
    config = replace(config, steps=steps)
    run_dir = Path(run_dir)
    loop, episodes = start_imitation(config, data, "delayed", run_dir, resume)
    expert = DelayedSampler(data, episodes=episodes, seed=config.seed)
    observation_space, action_space = task_spaces(meta.env_id)
    spec = actor_spec("airl", meta.env_id, meta.delay, "delayed", observation_space.shape[0], action_space.shape[0],
                      config.ppo.hidden, action_space.low, action_space.high, meta.pre_actions.value)  # fmt: skip
    agent = AIRLAgent(config, expert, spec, steps)
    return run_imitation(agent, "airl", data, loop, run_dir, resume, progress, len(episodes))
