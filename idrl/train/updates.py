"""The two small pieces every learner's update shares: one gradient step, and Polyak averaging."""

from __future__ import annotations

import torch
from torch import nn


def gradient_step(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    """Zero the gradients, backpropagate `loss`, step `opt`.

    Then drop autocast's cache of low-precision weight copies: it is kept for a whole autocast
    region and keyed on the tensor, not on its version, so without this every later forward pass
    of an update under `--bf16` would still use the weights of before the step.
    """
    opt.zero_grad()
    loss.backward()
    opt.step()
    torch.clear_autocast_cache()


@torch.no_grad()
def polyak(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, parameter by parameter (the critics' slow copies)."""
    for p, p_targ in zip(source.parameters(), target.parameters(), strict=True):
        p_targ.lerp_(p, tau)
