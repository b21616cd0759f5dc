"""Rollouts of a policy in the delayed environment, batched over Gymnasium vector environments.

Episode i is reset with seed `seed + i` and draws its random actions from its own generator, and the
episodes come back in index order, so a random policy's data does not depend on `num_envs`; a
network's batched actions round differently with the batch size, which a chaotic task can grow into
other episodes (docs/datasets.md), so `num_envs` is part of what makes a run repeatable.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

from idrl import interrupt
from idrl.delay import ObservationMode, PreActions
from idrl.envs import env_factory
from idrl.errors import IdrlError
from idrl.policy import Policy

ACTION_STREAM = 0xAC7  # mixed into episode seeds for the policy's generator


@dataclass(frozen=True)
class Episode:
    """One episode as the delayed agent lived it. T steps; rows of `observations` are o_0..o_T."""

    seed: int
    observations: np.ndarray  # (T+1, |S|) delayed observations o_t = s_{max(t-D,0)}
    actions: np.ndarray  # (T, |A|)
    rewards: np.ndarray  # (T,)
    terminations: np.ndarray  # (T,) bool
    truncations: np.ndarray  # (T,) bool
    states: np.ndarray  # (T+1, |S|) true states s_t, for analysis only
    pre_actions: np.ndarray  # (D, |A|) the pre-episode actions a_{-D..-1}
    augmented: np.ndarray | None = field(default=None, repr=False)  # (T+1, dim x) as the wrapper gave them

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def ret(self) -> float:
        return float(self.rewards.sum())


class _Open:
    """The growing record of an episode in one vector slot."""

    def __init__(self, index: int, seed: int, obs: np.ndarray, state: np.ndarray, pre: np.ndarray) -> None:
        self.index, self.seed = index, seed
        self.rng = np.random.default_rng([seed, ACTION_STREAM])
        self.aug, self.states, self.pre = [obs], [state], pre
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.terms: list[bool] = []
        self.truncs: list[bool] = []

    def close(self, obs_dim: int, keep_augmented: bool) -> Episode:
        aug = np.stack(self.aug)
        return Episode(
            seed=self.seed,
            observations=aug[:, :obs_dim].copy(),  # x_t starts with s_{t-D}: that is o_t
            actions=np.stack(self.actions),
            rewards=np.asarray(self.rewards, dtype=np.float64),
            terminations=np.asarray(self.terms, dtype=bool),
            truncations=np.asarray(self.truncs, dtype=bool),
            states=np.stack(self.states),
            pre_actions=self.pre,
            augmented=aug if keep_augmented else None,
        )


def rollouts(
    env_id: str,
    delay: int,
    policy: Policy,
    n_episodes: int,
    seed: int = 0,
    num_envs: int = 1,
    pre_actions: PreActions = PreActions.ZEROS,
    keep_augmented: bool = False,
    processes: bool = False,
) -> Iterator[Episode]:
    """Yield `n_episodes` episodes of `policy` in index order (episode i uses seed `seed + i`).

    With `processes`, each of the `num_envs` environments steps in a worker process of its own
    (Gymnasium's AsyncVectorEnv) while this process runs the batched policy; the data are the same.
    """
    if n_episodes < 1:
        raise IdrlError(f"the number of episodes must be at least 1, got {n_episodes}")
    if num_envs < 1:
        raise IdrlError(f"--num-envs must be at least 1, got {num_envs}")
    num_envs = min(num_envs, n_episodes)
    # The wrapper runs in augmented mode: x_t serves augmented policies and its head is o_t.
    factory = env_factory(env_id, delay, observation="augmented", pre_actions=pre_actions.value)
    vector = AsyncVectorEnv if processes else SyncVectorEnv
    envs = vector([factory] * num_envs, autoreset_mode=AutoresetMode.DISABLED)
    action_space: gym.spaces.Box = envs.single_action_space
    obs_dim = envs.single_observation_space.shape[0] - delay * action_space.shape[0]
    try:
        obs, info = envs.reset(seed=[seed + k for k in range(num_envs)])
        slots: list[_Open | None] = [
            _Open(k, seed + k, obs[k], info["state"][k], info["pre_actions"][k]) for k in range(num_envs)
        ]
        next_index, finished, pending = num_envs, {}, 0
        while any(s is not None for s in slots):
            interrupt.check()
            live = [s for s in slots if s is not None]
            inputs = obs if policy.observation is ObservationMode.AUGMENTED else obs[:, :obs_dim]
            rows = [k for k, s in enumerate(slots) if s is not None]
            actions = np.zeros((num_envs, *action_space.shape), dtype=action_space.dtype)
            actions[rows] = np.asarray(
                policy.act(inputs[rows], [s.rng for s in live]), dtype=action_space.dtype
            )
            obs, rewards, terms, truncs, info = envs.step(actions)
            for k in rows:
                s = slots[k]
                s.actions.append(actions[k])
                s.rewards.append(float(rewards[k]))
                s.terms.append(bool(terms[k]))
                s.truncs.append(bool(truncs[k]))
                s.aug.append(obs[k])
                s.states.append(info["state"][k])
            done = terms | truncs
            if not done.any():
                continue
            # Idle slots (nothing left to start) are reset too, with no seed, and then ignored.
            reset_seeds: list[int | None] = []
            starts: dict[int, int] = {}
            for k in range(num_envs):
                if done[k] and slots[k] is not None:
                    finished[slots[k].index] = slots[k].close(obs_dim, keep_augmented)
                    slots[k] = None
                if done[k] and next_index < n_episodes:
                    starts[k] = next_index
                    next_index += 1
                reset_seeds.append(seed + starts[k] if k in starts else None)
            obs, reset_info = envs.reset(seed=reset_seeds, options={"reset_mask": done})
            for k, index in starts.items():
                slots[k] = _Open(
                    index, seed + index, obs[k], reset_info["state"][k], reset_info["pre_actions"][k]
                )
            while pending in finished:
                yield finished.pop(pending)
                pending += 1
    finally:
        envs.close()
