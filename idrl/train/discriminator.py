"""The one discriminator of the adversarial trainers (IDRL, DAC): loss, gradient penalty, reward."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from idrl.errors import IdrlError
from idrl.nets import Tanh, mlp
from idrl.train.updates import gradient_step


@dataclass(frozen=True)
class DiscriminatorConfig:
    """DAC's discriminator (256-tanh-256-tanh-1) with the paper's options."""

    PREDATED: ClassVar[dict[str, object]] = {"absorbing_log_pi": "policy"}  # what older runs had

    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    grad_penalty: float = 10.0
    entropy_weight: float = 1e-3
    form: str = "airl"  # "airl": D = exp(R) / (exp(R) + pi(a|x)) (the paper's); "logit": D = sigmoid(R)
    delta: float = 1e-8  # the paper's marginal constant in the reward; not given there: our choice
    # AIRL form off-policy: log pi of old replay actions under today's policy can reach -1e3 and blow
    # the logits up (seen on InvertedPendulum). Clamped to +-log_pi_clamp: our stabilisation.
    log_pi_clamp: float = 10.0
    # log pi on DAC's absorbing rows in the AIRL form. "zero": expert and agent alike take the absorbing
    # state's zero action with probability 1, so log pi = 0 there (our choice; the paper is silent).
    # "policy": the actor's density of the zero action at the absorbing input, where the actor never
    # acts: an arbitrary shift of the reward for ending an episode, up to log_pi_clamp (docs/idrl.md).
    absorbing_log_pi: str = "zero"
    # AIRL's shaping (Fu et al.): R(x, a, x') = g(x, a) + gamma (1 - done) h(x') - h(x), h an MLP with
    # these hidden sizes; None: R = g(x, a), as DAC and IDRL use it
    shaping: tuple[int, ...] | None = None
    gamma: float = 0.99

    def __post_init__(self) -> None:
        if self.form not in ("airl", "logit"):
            raise IdrlError(f"disc.form must be airl or logit, got {self.form!r}")
        if self.absorbing_log_pi not in ("zero", "policy"):
            raise IdrlError(f"disc.absorbing_log_pi must be zero or policy, got {self.absorbing_log_pi!r}")


class Discriminator(nn.Module):
    """R_theta(x, a): an MLP on the concatenated input; D = sigmoid(R - log pi) or sigmoid(R)."""

    def __init__(self, x_dim: int, act_dim: int, config: DiscriminatorConfig) -> None:
        super().__init__()
        self.config = config
        self.net = mlp(x_dim + act_dim, 1, config.hidden, activation=Tanh)  # g
        if config.shaping is not None:
            self.shaping = mlp(x_dim, 1, config.shaping, activation=Tanh)  # h
        self.opt = torch.optim.Adam(self.parameters(), lr=config.lr, fused=True)

    def logit(
        self,
        x: torch.Tensor,
        action: torch.Tensor,
        log_pi: torch.Tensor | None,
        next_x: torch.Tensor | None = None,
        done: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """log D - log(1 - D): R - log pi(a|x) in the AIRL form, R in the logit form; R = g(x, a), or
        with shaping g(x, a) + gamma (1 - done) h(x') - h(x) (then `next_x` and `done` are needed)."""
        r = self.net(torch.cat([x, action], dim=-1)).squeeze(-1)
        if self.config.shaping is not None:
            h, h_next = self.shaping(x).squeeze(-1), self.shaping(next_x).squeeze(-1)
            r = r + self.config.gamma * (1 - done) * h_next - h
        if self.config.form != "airl":
            return r
        bound = self.config.log_pi_clamp
        return r - log_pi.clamp(-bound, bound)

    def update(
        self,
        expert: tuple[torch.Tensor | None, ...],
        policy: tuple[torch.Tensor | None, ...],
    ) -> dict[str, float]:
        """One step on the paper's Eq. (disc_loss), expert samples as positives:

            L = -E_exp[log D(x, a)] - E_replay[log(1 - D(x, a))] + L_grad + L_entropy

        (the off-policy form, without importance weights). L_grad = w_gp E[(||grad_z R(z)||_2 - 1)^2]
        at per-sample interpolates z = u (x, a)_replay + (1 - u) (x, a)_expert, u ~ U(0, 1), on R's input
        (the policy's log pi is not a function of theta); L_entropy = -w_ent E[H(Bernoulli(D))].
        Each tuple is (x, action, log pi(action|x) under the current policy, or None for "logit"), and
        with shaping also (x', done). A zero penalty weight skips the penalty's computation.
        """
        cfg = self.config
        both = tuple(None if e is None else torch.cat([e, p]) for e, p in zip(expert, policy, strict=True))
        logit_e, logit_p = self.logit(*both).split([len(expert[0]), len(policy[0])])  # one pass for both
        bce = F.binary_cross_entropy_with_logits(
            logit_e, torch.ones_like(logit_e)
        ) + F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p))
        logits = torch.cat([logit_e, logit_p])
        entropy = (
            F.softplus(logits) - logits * torch.sigmoid(logits)
        ).mean()  # Bernoulli entropy from logits
        penalty = torch.zeros((), device=logits.device)
        if cfg.grad_penalty:
            z_e, z_p = torch.cat(expert[:2], dim=-1), torch.cat(policy[:2], dim=-1)
            u = torch.rand(len(z_e), 1, device=z_e.device)
            z = (u * z_p + (1 - u) * z_e).requires_grad_(True)
            (grad,) = torch.autograd.grad(self.net(z).sum(), z, create_graph=True)
            penalty = ((grad.norm(dim=-1) - 1) ** 2).mean()
        loss = bce + cfg.grad_penalty * penalty - cfg.entropy_weight * entropy
        gradient_step(self.opt, loss)
        return {
            "disc_loss": bce.item(),
            "disc_grad_penalty": penalty.item(),
            "disc_expert_accuracy": (logit_e > 0).float().mean().item(),
            "disc_replay_accuracy": (logit_p < 0).float().mean().item(),
        }

    @torch.no_grad()
    def reward(self, *inputs: torch.Tensor | None) -> torch.Tensor:
        """The paper's Eq. (reward_design): log(D + delta) - log(1 - D + delta), discriminator frozen;
        `inputs` as `logit` takes them."""
        d = torch.sigmoid(self.logit(*inputs))
        return torch.log(d + self.config.delta) - torch.log(1 - d + self.config.delta)
