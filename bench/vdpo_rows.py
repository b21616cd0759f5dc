"""The rows of a VDPO run's checkpoint, split for the offline belief and student benches.

A VDPO checkpoint holds every x_t its delayed policy collected with the true s_{t-D+1..t}; the
benches train fresh models on all but the last `test_rows` of them and measure on those.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from idrl.experts.vdpo import VDPOConfig
from idrl.nets import RolloutBelief
from idrl.policy import load_policy


@dataclass(frozen=True)
class VDPORows:
    config: VDPOConfig  # the run's, from its config.json
    state: dict[str, Any]  # the checkpoint (its "actor" weights, "step", ...)
    teacher: torch.nn.Module  # the teacher's actor, the target of the run's KL
    obs_dim: int
    train_x: torch.Tensor  # x_t
    train_w: torch.Tensor  # the true s_{t-D+1..t}, concatenated
    test_x: torch.Tensor  # the last `test_rows`, never trained on
    test_w: torch.Tensor

    def own_belief(self) -> RolloutBelief:
        """The rollout belief the run trained (on every row, the last ones included)."""
        belief = RolloutBelief(
            self.obs_dim, self.teacher.action_scale.shape[-1], self.config.delay, self.config.belief_hidden
        )
        prefix = "belief."
        belief.load_state_dict(
            {k.removeprefix(prefix): v for k, v in self.state["actor"].items() if k.startswith(prefix)}
        )
        return belief


def load_rows(checkpoint: Path, test_rows: int) -> VDPORows:
    saved = json.loads((checkpoint.parent / "config.json").read_text())
    config = VDPOConfig(
        **{**saved, "hidden": tuple(saved["hidden"]), "belief_hidden": tuple(saved["belief_hidden"])}
    )
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    x, window = state["x"].float(), state["targets"].float()
    return VDPORows(
        config=config,
        state=state,
        teacher=load_policy(config.teacher).actor,
        obs_dim=window.shape[1] // config.delay,
        train_x=x[:-test_rows],
        train_w=window[:-test_rows],
        test_x=x[-test_rows:],
        test_w=window[-test_rows:],
    )
