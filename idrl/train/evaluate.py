"""The one evaluator: deterministic episodes of a policy in the delayed environment, on seeds of their own."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idrl import interrupt
from idrl.delay import PreActions
from idrl.policy import Policy
from idrl.rollout import rollouts

EVAL_SEED_BASE = 1_000_000_000  # training episodes use seeds far below this: no overlap


@dataclass(frozen=True)
class Evaluation:
    returns: tuple[float, ...]
    lengths: tuple[int, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))


def evaluate(
    policy: Policy,
    env_id: str,
    delay: int,
    episodes: int,
    seed: int = 0,
    pre_actions: PreActions = PreActions.ZEROS,
    num_envs: int | None = None,
) -> Evaluation:
    """Returns of `episodes` episodes (policy's own action choice; pass a deterministic policy).
    Shielded: a stop requested meanwhile (a first Ctrl-C in a training run, a sweep's time limit)
    waits for the whole figure, and the caller's next safe point (a run's checkpoint)."""
    base = EVAL_SEED_BASE + seed * 10_000
    with interrupt.shielded():
        eps = list(rollouts(env_id, delay, policy, episodes, base, num_envs or episodes, pre_actions))
    return Evaluation(tuple(e.ret for e in eps), tuple(e.length for e in eps))
