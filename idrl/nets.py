"""Network building blocks shared by every policy and trainer."""

from __future__ import annotations

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # the SAC range of the reference code, via a tanh rescale


def mlp(
    in_dim: int, out_dim: int, hidden: tuple[int, ...], activation: type[nn.Module] = nn.ReLU
) -> nn.Sequential:
    """A plain MLP: Linear, activation, ..., Linear."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), activation()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class SquashedGaussianActor(nn.Module):
    """The SAC actor: a Gaussian over pre-tanh actions, squashed and rescaled to the action box."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        action_low: torch.Tensor,
        action_high: torch.Tensor,
    ) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, 2 * act_dim, hidden)
        self.register_buffer("action_scale", (action_high - action_low) / 2)
        self.register_buffer("action_bias", (action_high + action_low) / 2)

    def distribution_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std of the pre-tanh Gaussian."""
        mean, raw = self.trunk(obs).chunk(2, dim=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        return mean, log_std

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action used for evaluation and for collecting demonstrations."""
        mean, _ = self.distribution_params(obs)
        return torch.tanh(mean) * self.action_scale + self.action_bias
