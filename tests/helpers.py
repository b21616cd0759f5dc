"""Small builders shared by the tests: collect a dataset in memory and on disk in one call."""

from __future__ import annotations

from pathlib import Path

from conftest import action_space

from idrl.data.writer import dataset_root, write_dataset
from idrl.delay import PreActions
from idrl.policy import RandomPolicy
from idrl.rollout import Episode, rollouts


def collect_both(
    env_id: str,
    delay: int,
    n: int,
    pre: PreActions = PreActions.ZEROS,
    seed: int = 0,
    num_envs: int = 2,
    dataset_id: str | None = None,
) -> tuple[list[Episode], Path]:
    """Episodes as the wrapper produced them (with x_t kept) and the dataset written from them."""
    episodes = list(
        rollouts(
            env_id, delay, RandomPolicy(action_space(env_id)), n, seed, num_envs, pre, keep_augmented=True
        )
    )
    dataset_id = dataset_id or f"test/{env_id.lower()}-d{delay}-{pre.value}-v0"
    path = write_dataset(
        episodes,
        dataset_id,
        env_id=env_id,
        delay=delay,
        pre_actions=pre,
        policy_name="random",
        checkpoint_hash=None,
        seed=seed,
        root=dataset_root(),
    )
    return episodes, path
