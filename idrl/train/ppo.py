"""The PPO core (CleanRL's ``ppo_continuous_action.py`` defaults), the policy optimiser of AIRL.

Rollouts of `num_steps`; GAE; `update_epochs` passes over `num_minibatches` minibatches; clipped
surrogate, clipped value loss, gradient-norm clipping, linearly annealed learning rate; running
observation normalisation and reward scaling by the running std of the discounted return (as
Gymnasium's NormalizeObservation / NormalizeReward wrappers that CleanRL uses). Deviations, for one
exportable policy class across idrl: the actor is the shared squashed-Gaussian actor (ReLU, a
state-dependent std, tanh squashing instead of clipping), and time-limit ends bootstrap from V(s')
(CleanRL treats them as terminal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from idrl.nets import SquashedGaussianActor, mlp


@dataclass(frozen=True)
class PPOConfig:
    hidden: tuple[int, ...] = (64, 64)
    lr: float = 3e-4
    anneal_lr: bool = True
    num_steps: int = 2048
    num_minibatches: int = 32
    update_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    obs_clip: float = 10.0
    reward_clip: float = 10.0


class RunningMeanStd:
    """Running mean and variance (parallel-update formula), as Gymnasium's normalisation wrappers keep."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, *self.mean.shape)
        mean, var, n = batch.mean(0), batch.var(0), len(batch)
        delta, total = mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var + 1e-8)

    def state_dict(self) -> dict[str, object]:  # tensors: checkpoints load with weights_only
        return {
            "mean": torch.from_numpy(np.array(self.mean)),
            "var": torch.from_numpy(np.array(self.var)),
            "count": float(self.count),
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        self.mean, self.var = state["mean"].numpy().copy(), state["var"].numpy().copy()
        self.count = float(state["count"])


class PPO(nn.Module):
    """Actor and critic on normalised observations, updated from a finished rollout by `update`."""

    def __init__(
        self, obs_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray, config: PPOConfig
    ) -> None:
        super().__init__()
        self.config = config
        lo, hi = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        self.actor = SquashedGaussianActor(obs_dim, act_dim, config.hidden, lo, hi)
        self.critic = mlp(obs_dim, 1, config.hidden)
        self.opt = torch.optim.Adam(self.parameters(), lr=config.lr, eps=1e-5)

    def update(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        log_probs: torch.Tensor,
        advantages: torch.Tensor,
        returns: torch.Tensor,
        values: torch.Tensor,
        progress: float,
        rng: np.random.Generator,
    ) -> dict[str, float]:
        """One PPO update on a rollout (Schulman et al. 2017, as in CleanRL):

            ratio = pi(a|s) / pi_old(a|s),  A normalised per minibatch,
            L_pi = E[max(-A ratio, -A clip(ratio, 1 - eps, 1 + eps))],
            L_v = 0.5 E[max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2)],
        minimising L_pi + vf_coef L_v over `update_epochs` shuffled passes, gradient norm clipped; the
        learning rate annealed linearly to 0 over the run (`progress` = fraction of it done).
        """
        cfg = self.config
        if cfg.anneal_lr:
            for group in self.opt.param_groups:
                group["lr"] = (1.0 - progress) * cfg.lr
        n = len(obs)
        size = n // cfg.num_minibatches
        clip_fracs = []
        for _ in range(cfg.update_epochs):
            order = rng.permutation(n)
            for start in range(0, n, size):
                idx = torch.from_numpy(order[start : start + size])
                new_log_prob = self.actor.log_prob(obs[idx], actions[idx])
                ratio = (new_log_prob - log_probs[idx]).exp()
                adv = advantages[idx]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_loss = torch.max(
                    -adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)
                ).mean()
                value = self.critic(obs[idx]).squeeze(-1)
                clipped = values[idx] + (value - values[idx]).clamp(-cfg.clip_coef, cfg.clip_coef)
                v_loss = 0.5 * torch.max((value - returns[idx]) ** 2, (clipped - returns[idx]) ** 2).mean()
                loss = pg_loss + cfg.vf_coef * v_loss
                self.opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.parameters(), cfg.max_grad_norm)
                self.opt.step()
                clip_fracs.append(((ratio - 1).abs() > cfg.clip_coef).float().mean().item())
        return {"pg_loss": pg_loss.item(), "v_loss": v_loss.item(), "clip_frac": float(np.mean(clip_fracs))}


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    ends: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimates and returns over a rollout of consecutive steps.

    delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t); the sum runs back until an episode
    end (`ends`: terminated or truncated), so a time limit bootstraps from V(s_{t+1}) and stops there.
    """
    advantages = np.zeros_like(rewards)
    last = 0.0
    for t in reversed(range(len(rewards))):
        delta = rewards[t] + gamma * (1 - terminated[t]) * next_values[t] - values[t]
        last = delta + gamma * lam * (1 - ends[t]) * last
        advantages[t] = last
    return advantages, advantages + values
