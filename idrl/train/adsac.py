"""AD-SAC: auxiliary-delay SAC (Wu et al. 2024), the policy optimiser of IDRL (the paper's Algorithm 2).

A long-delay actor pi^D acts on x^D; an auxiliary actor pi^tau acts on the short-delay state x^tau
(tau = 0: the true current state, which the simulator provides during online training); twin
critics learn Q^tau on (x^tau, a). Rewards come from outside (the discriminator), recomputed for
every batch from the stored per-step inputs, so nothing stale sits in the replay.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from idrl.nets import SquashedGaussianActor, TwinQ
from idrl.train.sac import SACConfig
from idrl.train.updates import gradient_step, polyak


@dataclass(frozen=True)
class ADSACConfig(SACConfig):
    """AD-SAC hyper-parameters: the SAC core's (the AD-RL reference code's defaults), n-step 3."""

    n_step: int = 3
    absorbing: bool = True  # DAC's absorbing states: indicator input to critics, bootstrap through ends
    # False: no auxiliary actor, critics on the acting actor's own input; plain SAC with n-step windows
    # and outside rewards (the idrl-noaux ablation, and DAC's policy optimiser)
    auxiliary: bool = True


class SequenceReplay:
    """Per-step rows in time order; n-step windows are cut at episode ends and at the write cursor."""

    def __init__(self, capacity: int, x_dim: int, tau_dim: int, act_dim: int) -> None:
        self.capacity, self.size, self.cursor = capacity, 0, 0
        self.arrays = {
            "x": np.zeros((capacity, x_dim), np.float32),
            "x_tau": np.zeros((capacity, tau_dim), np.float32),
            "action": np.zeros((capacity, act_dim), np.float32),
            "next_x": np.zeros((capacity, x_dim), np.float32),
            "next_x_tau": np.zeros((capacity, tau_dim), np.float32),
            "terminated": np.zeros(capacity, np.float32),
            "end": np.zeros(capacity, bool),  # terminated or truncated: no window continues past it
            "absorbing": np.zeros(capacity, np.float32),  # DAC's absorbing transition
            "next_absorbing": np.zeros(capacity, np.float32),
        }

    def add(self, **row: object) -> None:
        """Write one row; fields not given are zero."""
        for key, value in self.arrays.items():
            value[self.cursor] = row.get(key, 0)
        self.cursor = (self.cursor + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample_rows(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        return rng.integers(0, self.size, size=batch_size)

    def windows(
        self, start: np.ndarray, n: int, device: torch.device | None = None
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """Rows start .. start + n - 1 of each window (B, n, ...) and their validity mask (B, n)."""
        rows = (start[:, None] + np.arange(n)) % self.capacity
        valid = np.ones(rows.shape, bool)
        for j in range(1, n):
            crosses = (
                self.arrays["end"][rows[:, j - 1]] | (rows[:, j] == self.cursor) | (rows[:, j] >= self.size)
            )
            valid[:, j] = valid[:, j - 1] & ~crosses
        batch = {k: torch.from_numpy(v[rows]).to(device) for k, v in self.arrays.items()}
        return batch, torch.from_numpy(valid).to(device)

    def state_dict(self) -> dict[str, object]:
        n = self.size
        return {
            "size": n,
            "cursor": self.cursor,
            **{k: torch.from_numpy(v[:n].copy()) for k, v in self.arrays.items()},
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        self.size, self.cursor = int(state["size"]), int(state["cursor"])
        for k, v in self.arrays.items():
            v[: self.size] = state[k].numpy()


RewardFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]  # (x^D, a, absorbing) -> r


class ADSAC(nn.Module):
    def __init__(
        self, x_dim: int, tau_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray, config: ADSACConfig
    ) -> None:
        super().__init__()
        self.config = config
        lo, hi = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        self.actor = SquashedGaussianActor(
            x_dim, act_dim, config.hidden, lo, hi
        )  # pi^D: acts and is exported
        if config.auxiliary:  # created here, before the critics, so that seeds give the same weights as ever
            self.aux_actor = SquashedGaussianActor(tau_dim, act_dim, config.hidden, lo, hi)  # pi^tau
        critic_dim = (tau_dim if config.auxiliary else x_dim) + int(config.absorbing)
        self.critic = TwinQ(critic_dim, act_dim, config.hidden)
        self.critic_target = TwinQ(critic_dim, act_dim, config.hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))  # alpha_D
        self.target_entropy = -float(act_dim) if config.target_entropy is None else config.target_entropy
        self.opts = {
            "actor": torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, fused=True),
            "critic": torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, fused=True),
            "alpha": torch.optim.Adam([self.log_alpha], lr=config.alpha_lr, fused=True),
        }
        if config.auxiliary:
            self.log_alpha_tau = nn.Parameter(torch.zeros(()))
            self.opts["aux_actor"] = torch.optim.Adam(
                self.aux_actor.parameters(), lr=config.actor_lr, fused=True
            )
            self.opts["alpha_tau"] = torch.optim.Adam([self.log_alpha_tau], lr=config.alpha_lr, fused=True)

    def update(
        self,
        batch: dict[str, torch.Tensor],
        valid: torch.Tensor,
        reward_fn: RewardFn,
        step: int,
        rng: np.random.Generator,
    ) -> dict[str, float]:
        """One AD-SAC step on a batch of n-step windows (B, n, ...) with validity mask (B, n).

        Rewards r_j = reward_fn(x^D_j, a_j, absorbing_j) for every valid row, R = sum_j gamma^j r_j over the k
        valid rows; the window's last valid row gives x'^D, x'^tau and done. Critic target:
            a1 ~ pi^tau(x'^tau), a2 ~ pi^D(x'^D),
            y = R + (1 - done) gamma^k min(Q1_targ(x'^tau, a1) - alpha_tau log pi^tau(a1|x'^tau),
                                           Q2_targ(x'^tau, a2) - alpha_D log pi^D(a2|x'^D))
        and MSE of Q1, Q2 at the first row's (x^tau, a). Every `policy_frequency` steps, as many actor
        steps, each a fair coin between
            pi^tau: alpha_tau log pi^tau(a|x^tau) - min_i Q_i(x^tau, a),  a ~ pi^tau(x^tau)
            pi^D:   alpha_D log pi^D(a|x^D) - min_i Q_i(x^tau, a),          a ~ pi^D(x^D)
        (the min of both critics, where the reference code used Q1), each with its temperature step.
        Then Polyak averaging of the target critics. With absorbing states, the critics' input x^tau
        carries DAC's indicator, and a true termination leads into the absorbing state (done = 0).
        Without the auxiliary (`auxiliary=False`) the critics take x^D itself and this is SAC:
            y = R + (1 - done) gamma^k (min_i Q_targ_i(x'^D, a') - alpha_D log pi^D(a'|x'^D)),  a' ~ pi^D(x'^D)
        with every actor step on pi^D.
        """
        cfg = self.config
        b, n = valid.shape
        maskf = valid.float()
        with torch.no_grad():
            flat = (
                batch["x"].reshape(b * n, -1),
                batch["action"].reshape(b * n, -1),
                batch["absorbing"].reshape(-1),
            )
            rewards = reward_fn(*flat).reshape(b, n)
            discounts = cfg.gamma ** torch.arange(n, dtype=torch.float32, device=valid.device)
            ret = (rewards * maskf * discounts).sum(-1)
            k = valid.sum(-1)
            last = (k - 1).long()
            pick = torch.arange(b, device=valid.device)
            next_x, next_tau = batch["next_x"][pick, last], batch["next_x_tau"][pick, last]
            aux = cfg.auxiliary
            next_critic_in = self._critic_input(
                next_tau if aux else next_x, batch["next_absorbing"][pick, last]
            )
            done = batch["terminated"][pick, last]
            if aux:
                a1, lp1 = self.aux_actor.sample(next_tau)
            a2, lp2 = self.actor.sample(next_x)
            if aux:
                q1_t = self.critic_target.q1(torch.cat([next_critic_in, a1], -1)).squeeze(
                    -1
                )  # each head once
                q2_t = self.critic_target.q2(torch.cat([next_critic_in, a2], -1)).squeeze(-1)
                soft = torch.min(q1_t - self.log_alpha_tau.exp() * lp1, q2_t - self.log_alpha.exp() * lp2)
            else:
                soft = torch.min(*self.critic_target(next_critic_in, a2)) - self.log_alpha.exp() * lp2
            target = ret + (1 - done) * cfg.gamma**k * soft
        x_tau, action, x = batch["x_tau"][:, 0], batch["action"][:, 0], batch["x"][:, 0]
        critic_in = self._critic_input(x_tau if cfg.auxiliary else x, batch["absorbing"][:, 0])
        q1, q2 = self.critic(critic_in, action)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self._step("critic", critic_loss)
        metrics = {
            "critic_loss": critic_loss.item(),
            "q": q1.mean().item(),
            "reward": rewards[valid].mean().item(),
        }

        if step % cfg.policy_frequency == 0:
            self.critic.requires_grad_(False)
            for _ in range(cfg.policy_frequency):
                aux = cfg.auxiliary and rng.random() < 0.5
                actor, obs, log_alpha, name = (
                    (self.aux_actor, x_tau, self.log_alpha_tau, "aux_actor")
                    if aux
                    else (self.actor, x, self.log_alpha, "actor")
                )
                a, log_prob = actor.sample(obs)
                q1_pi, q2_pi = self.critic(critic_in, a)
                self._step(name, (log_alpha.exp().detach() * log_prob - torch.min(q1_pi, q2_pi)).mean())
                alpha_name = "alpha_tau" if aux else "alpha"
                self._step(alpha_name, -(log_alpha * (log_prob.detach() + self.target_entropy)).mean())
            self.critic.requires_grad_(True)
            metrics.update(alpha=self.log_alpha.exp().item())
            if cfg.auxiliary:
                metrics.update(alpha_tau=self.log_alpha_tau.exp().item())

        polyak(self.critic_target, self.critic, cfg.tau)
        return metrics

    def _critic_input(self, x_tau: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
        """x^tau, with DAC's absorbing indicator appended when absorbing states are on."""
        return torch.cat([x_tau, absorbing[:, None]], dim=-1) if self.config.absorbing else x_tau

    def _step(self, name: str, loss: torch.Tensor) -> None:
        gradient_step(self.opts[name], loss)

    def optim_state(self) -> dict[str, object]:
        return {k: opt.state_dict() for k, opt in self.opts.items()}

    def load_optim_state(self, state: dict[str, object]) -> None:
        for k, v in state.items():
            self.opts[k].load_state_dict(v)
