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


def assert_same_policy(a: Path, b: Path) -> None:
    """Two exported policies hold bit-identical weights (a resumed run against a straight one)."""
    import torch

    from idrl.policy import load_policy

    wa, wb = load_policy(a).actor.state_dict(), load_policy(b).actor.state_dict()
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
