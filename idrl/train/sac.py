"""The one SAC core of idrl (CleanRL-level defaults). Experts, IDRL's AD-SAC and the baselines build on it.

Defaults follow CleanRL's ``sac_continuous_action.py``: 256-256 ReLU networks, actor lr 3e-4,
critic and temperature lr 1e-3, batch 256, Polyak tau 0.005, gamma 0.99, automatic temperature with
target entropy -|A|, learning starts after 5,000 steps, two actor updates every second step
(`policy_frequency`). n-step returns are an option (the replay folds them in).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from idrl.nets import SquashedGaussianActor, TwinQ
from idrl.train.updates import gradient_step, polyak


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters of the SAC update."""

    hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    learning_starts: int = 5_000
    policy_frequency: int = 2
    n_step: int = 1
    buffer_size: int = 1_000_000
    target_entropy: float | None = None  # None: -|A|


class SAC(nn.Module):
    """Actor, twin critics with targets, and a learned temperature, updated by `update`."""

    def __init__(
        self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray, config: SACConfig
    ) -> None:
        super().__init__()
        self.config = config
        low = torch.as_tensor(action_low, dtype=torch.float32)
        high = torch.as_tensor(action_high, dtype=torch.float32)
        self.actor = SquashedGaussianActor(obs_dim, act_dim, config.hidden, low, high)
        self.critic = TwinQ(obs_dim, act_dim, config.hidden)
        self.critic_target = TwinQ(obs_dim, act_dim, config.hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        self.target_entropy = -float(act_dim) if config.target_entropy is None else config.target_entropy
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr, fused=True)

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp().detach()

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of observations: sampled for exploration, the mean for evaluation."""
        x = torch.as_tensor(obs, dtype=torch.float32)
        action = self.actor.mean_action(x) if deterministic else self.actor.sample(x)[0]
        return action.numpy()

    def update(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, float]:
        """One SAC step on a replay batch (Haarnoja et al. 2018, as in CleanRL).

        Critic target, with k-step returns R and discount gamma^k stored in the batch:
            y = R + (1 - done) gamma^k (min_i Q_targ_i(s', a') - alpha log pi(a'|s')),  a' ~ pi(s')
        Critic loss: MSE of both critics to y. Every `policy_frequency` steps, as many actor steps on
            alpha log pi(a|s) - min_i Q_i(s, a),  a ~ pi(s)
        each followed by a temperature step on -log_alpha (log pi(a|s) + target_entropy). Then Polyak
        averaging of the target critics with rate tau.

        The actor may see other inputs than the critics (asymmetric actor-critic): the batch's
        optional ``actor_obs`` and ``actor_next_obs`` (a noisy copy of the state, for a teacher
        robust to a delayed expert's belief error) replace ``obs`` and ``next_obs`` wherever pi reads them.
        """
        cfg = self.config
        actor_obs = batch.get("actor_obs", batch["obs"])
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(batch.get("actor_next_obs", batch["next_obs"]))
            q1_t, q2_t = self.critic_target(batch["next_obs"], next_action)
            soft_value = torch.min(q1_t, q2_t) - self.alpha * next_log_prob
            target = batch["reward"] + (1 - batch["done"]) * batch["discount"] * soft_value
        q1, q2 = self.critic(batch["obs"], batch["action"])
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        gradient_step(self.critic_opt, critic_loss)
        metrics = {"critic_loss": critic_loss.item(), "q": q1.mean().item()}

        if step % cfg.policy_frequency == 0:
            self.critic.requires_grad_(False)  # the actor step needs dQ/da only, not critic weight grads
            for _ in range(cfg.policy_frequency):
                action, log_prob = self.actor.sample(actor_obs)
                q1_pi, q2_pi = self.critic(batch["obs"], action)
                actor_loss = (self.alpha * log_prob - torch.min(q1_pi, q2_pi)).mean()
                gradient_step(self.actor_opt, actor_loss)
                alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
                gradient_step(self.alpha_opt, alpha_loss)
            self.critic.requires_grad_(True)
            metrics.update(
                actor_loss=actor_loss.item(), alpha=self.alpha.item(), entropy=-log_prob.mean().item()
            )

        polyak(self.critic_target, self.critic, cfg.tau)
        return metrics

    def optim_state(self) -> dict[str, object]:
        return {k: getattr(self, k).state_dict() for k in ("actor_opt", "critic_opt", "alpha_opt")}

    def load_optim_state(self, state: dict[str, object]) -> None:
        for k, v in state.items():
            getattr(self, k).load_state_dict(v)
