"""`collect`: roll a policy out in the delayed environment and write the episodes as a dataset."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from idrl.data.format import check_dataset_id, default_dataset_id
from idrl.data.writer import dataset_root, write_dataset
from idrl.delay import ObservationMode, PreActions, check_delay, parse_pre_actions
from idrl.envs import DEFAULT_TASK, check_env_id, make_env
from idrl.errors import IdrlError
from idrl.policy import Policy, RandomPolicy, load_policy
from idrl.threads import check_threads

if TYPE_CHECKING:
    from idrl.rollout import Episode


@dataclass(frozen=True)
class CollectConfig:
    """Everything that decides a collected dataset; saved in its metadata."""

    env_id: str = DEFAULT_TASK
    delay: int = 5
    n_episodes: int = 10
    policy: str = "expert"  # "expert" (the shipped one for env and delay), "random", or a policy folder
    seed: int = 0
    num_envs: int = 1
    processes: bool = False  # step each environment in a worker process of its own
    pre_actions: str | None = None  # None: the policy's convention, or zeros for the random policy
    dataset_id: str | None = None  # None: the standard id for env, delay and policy
    out: str | None = None  # a Minari root to write into instead of the standard one
    force: bool = False
    threads: int = 1  # torch threads for the policy: small batches run fastest on one, and alike everywhere


@dataclass(frozen=True)
class ActingPolicy:
    """The policy that will act, with what the dataset records of it."""

    policy: Policy
    pre_actions: PreActions
    label: str  # the <policy> part of the default dataset id: random, expert, or the policy's name
    card: dict | None = None  # a shipped expert's card


def resolve_policy(config: CollectConfig) -> ActingPolicy:
    """The acting policy and the pre-episode convention; `IdrlError` if the policy does not fit."""
    with make_env(config.env_id, config.delay) as env:
        observation_space, action_space = env.observation_space, env.action_space
    if config.policy == "random":
        return ActingPolicy(
            RandomPolicy(action_space), parse_pre_actions(config.pre_actions or "zeros"), "random"
        )
    card = None
    if config.policy == "expert":
        from idrl.experts.zoo import find_expert

        entry = find_expert(config.env_id, config.delay)
        path, card = entry.path, entry.card
    else:
        path = config.policy
    policy = load_policy(path)
    spec = policy.spec
    if spec.env_id != config.env_id:
        raise IdrlError(
            f"the policy at {path} is for {spec.env_id}, not {config.env_id}: pass --env {spec.env_id}"
        )
    if spec.delay != config.delay:
        raise IdrlError(
            f"the policy at {path} acts under delay {spec.delay}, not {config.delay}: pass --delay {spec.delay}"
        )
    expected = observation_space.shape[0] + (
        spec.delay * action_space.shape[0] if policy.observation is ObservationMode.AUGMENTED else 0
    )
    if spec.obs_dim != expected or spec.act_dim != action_space.shape[0]:
        raise IdrlError(f"the policy at {path} has input/output sizes that do not fit {config.env_id}")
    label = "expert" if card is not None else spec.name
    return ActingPolicy(policy, parse_pre_actions(config.pre_actions or spec.pre_actions), label, card)


def collect(config: CollectConfig, progress: bool = True, command: str | None = None) -> Path:
    """Collect `config.n_episodes` episodes and write them atomically; return the dataset folder."""
    check_delay(config.delay)
    if config.n_episodes < 1:
        raise IdrlError(f"--n must be at least 1, got {config.n_episodes}")
    if config.num_envs < 1:
        raise IdrlError(f"--num-envs must be at least 1, got {config.num_envs}")
    check_threads(config.threads)
    check_env_id(config.env_id)
    if config.dataset_id is not None:
        check_dataset_id(config.dataset_id)
    import torch

    torch.set_num_threads(config.threads)
    acting = resolve_policy(config)
    policy, pre_actions = acting.policy, acting.pre_actions
    dataset_id = check_dataset_id(
        config.dataset_id or default_dataset_id(config.env_id, config.delay, acting.label)
    )
    root = dataset_root(config.out)
    if (root / dataset_id).exists() and not config.force:  # refuse before the work, not after
        raise IdrlError(
            f"dataset {dataset_id} already exists at {root / dataset_id}: pass --force to replace it, or bump -vN"
        )

    from idrl.rollout import rollouts

    episodes = rollouts(
        config.env_id, config.delay, policy, config.n_episodes, config.seed, config.num_envs, pre_actions,
        processes=config.processes,
    )  # fmt: skip
    bar = tqdm(
        episodes, total=config.n_episodes, unit="ep", disable=not progress, desc=f"collect {dataset_id}"
    )
    returns: list[float] = []

    def shown() -> Iterator[Episode]:
        for ep in bar:
            returns.append(ep.ret)
            bar.set_postfix(ret=f"{np.mean(returns[-100:]):.1f}", refresh=False)
            yield ep

    return write_dataset(
        shown(),
        dataset_id,
        env_id=config.env_id,
        delay=config.delay,
        pre_actions=pre_actions,
        policy_name=policy.name,
        checkpoint_hash=policy.checkpoint_hash,
        seed=config.seed,
        root=root,
        force=config.force,
        command=command,
        config={**asdict(config), "pre_actions": pre_actions.value},
        policy_card=acting.card,
        description=f"{policy.name} policy on {config.env_id} under a constant observation delay of {config.delay} steps",
    )
