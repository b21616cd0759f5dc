"""Seedable, torch-ready samplers of transitions from a `DelayedDataset`.

* `AugmentedSampler`: (x_t, a_t, r_t, x_{t+1}, terminated, truncated) with x the augmented state for
  any delay D' >= the dataset's delay D (an older observation can always be used; a shorter delay
  would need states the data never recorded, and is refused).
* `DelayedSampler`: (o_t, a_t, r_t, o_{t+1}, ...) with o_t = s_{t-D}, for the baselines on
  delayed observations.

Both index within one episode only (a transition never crosses an episode boundary), keep
termination and time-limit truncation apart, and build x_t with the index functions and `augment`
of `idrl.delay`: the same ones the environment wrapper uses online. Nothing is copied D-fold: x_t is
gathered per batch from the flat observations and one padded copy of the actions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from idrl.data.loader import DelayedDataset
from idrl.delay import action_window, augment, check_delay, observed_index
from idrl.errors import IdrlError


@dataclass(frozen=True)
class AugmentedBatch:
    """A batch of augmented transitions; `x` and `next_x` have |S| + D'|A| columns."""

    x: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_x: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


@dataclass(frozen=True)
class DelayedBatch:
    """A batch of delayed-observation transitions (s_{t-D}, a_t, r_t, s_{t-D+1})."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


class _Sampler:
    """The shared part: which steps may be drawn, the generator, and the per-step tensors."""

    def __init__(
        self,
        data: DelayedDataset,
        episodes: Sequence[int] | np.ndarray | None,
        seed: int,
        device: str | torch.device,
        dtype: torch.dtype,
    ) -> None:
        self.data = data
        self.episodes = (
            np.arange(data.num_episodes) if episodes is None else np.asarray(episodes, dtype=np.int64)
        )
        if self.episodes.size == 0 or self.episodes.min() < 0 or self.episodes.max() >= data.num_episodes:
            raise IdrlError(f"episode indices must lie in [0, {data.num_episodes})")
        self.device, self.dtype = torch.device(device), dtype
        self.rng = np.random.default_rng(seed)
        lengths = data.lengths[self.episodes]
        # For every drawable step: its episode (position in self.episodes), t, and global step row.
        self._step_episode = np.repeat(np.arange(len(self.episodes)), lengths)
        first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self._step_t = np.arange(int(lengths.sum())) - np.repeat(first, lengths)
        self._step_row = data.step_starts[self.episodes][self._step_episode] + self._step_t
        self._obs_starts = data.obs_starts[self.episodes]
        self.observations = self._tensor(data.observations)
        self.rewards = self._tensor(data.rewards)
        self.terminated = torch.as_tensor(data.terminations, device=self.device)
        self.truncated = torch.as_tensor(data.truncations, device=self.device)

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(array, device=self.device).to(self.dtype)

    @property
    def num_transitions(self) -> int:
        return len(self._step_t)

    def _index(self, rows: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(rows)).to(self.device)

    def draw(self, batch_size: int) -> np.ndarray:
        """Uniform transition indices from the sampler's generator."""
        return self.rng.integers(0, self.num_transitions, size=batch_size)


class AugmentedSampler(_Sampler):
    """Augmented transitions for delay `delay` (default: the dataset's own)."""

    def __init__(
        self,
        data: DelayedDataset,
        delay: int | None = None,
        episodes: Sequence[int] | np.ndarray | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.delay = data.delay if delay is None else check_delay(delay)
        if self.delay < data.delay:
            raise IdrlError(
                f"cannot rebuild delay {self.delay} from {data.name}, recorded under delay {data.delay}: "
                f"the states s_(t-{self.delay}) were never observed; use a delay >= {data.delay}"
            )
        super().__init__(data, episodes, seed, device, dtype)
        # o_k = s_max(k-D,0), so s_max(t-D',0) = o_max(t-(D'-D),0): the observation index shifts by D'-D.
        self._shift = self.delay - data.delay
        self._ext_starts, ext = self._extended_actions()
        self.ext_actions = self._tensor(ext)
        self.actions = self._tensor(data.actions)

    def _extended_actions(self) -> tuple[np.ndarray, np.ndarray]:
        """Per episode the sequence e = (a_{-D'}..a_{-1}, a_0..a_{T-1}), concatenated.

        Slots older than the dataset's own D pre-episode actions are zeros (see `idrl.delay`).
        """
        data, delay = self.data, self.delay
        lengths = data.lengths[self.episodes]
        starts = np.concatenate([[0], np.cumsum(lengths + delay)[:-1]])
        ext = np.zeros((int((lengths + delay).sum()), data.act_dim), dtype=data.actions.dtype)
        ext[starts[self._step_episode] + delay + self._step_t] = data.actions[self._step_row]
        if data.delay:
            slots = np.arange(self._shift, delay)
            ext[(starts[:, None] + slots).ravel()] = data.pre_actions[self.episodes].reshape(-1, data.act_dim)
        return starts, ext

    def _states(self, episode: np.ndarray, t: np.ndarray) -> torch.Tensor:
        """x_t for positions `episode` (into self.episodes) and steps `t`, gathered in one go."""
        obs_rows = self._obs_starts[episode] + observed_index(t, self._shift)
        act_rows = self._ext_starts[episode][..., None] + action_window(t, self.delay)
        state = self.observations[self._index(obs_rows)]
        window = self.ext_actions[self._index(act_rows.reshape(-1))].reshape(
            len(t), self.delay, self.data.act_dim
        )
        return augment(state, window)

    def transitions(self, indices: np.ndarray) -> AugmentedBatch:
        """The transitions with the given indices in [0, num_transitions)."""
        episode, t = self._step_episode[indices], self._step_t[indices]
        both = self._states(np.concatenate([episode, episode]), np.concatenate([t, t + 1]))
        rows = self._index(self._step_row[indices])
        n = len(indices)
        return AugmentedBatch(
            x=both[:n],
            action=self.actions[rows],
            reward=self.rewards[rows],
            next_x=both[n:],
            terminated=self.terminated[rows],
            truncated=self.truncated[rows],
        )

    def sample(self, batch_size: int) -> AugmentedBatch:
        return self.transitions(self.draw(batch_size))

    def episode_states(self, position: int) -> torch.Tensor:
        """x_0 .. x_T of the episode at `position` in `self.episodes`: (T+1, |S| + D'|A|)."""
        length = int(self.data.lengths[self.episodes[position]])
        return self._states(np.full(length + 1, position), np.arange(length + 1))


class DelayedSampler(_Sampler):
    """Delayed-observation transitions (o_t, a_t, r_t, o_{t+1}), o_t = s_{t-D}, for the baselines."""

    def __init__(
        self,
        data: DelayedDataset,
        episodes: Sequence[int] | np.ndarray | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__(data, episodes, seed, device, dtype)
        self.actions = self._tensor(data.actions)

    def transitions(self, indices: np.ndarray) -> DelayedBatch:
        episode, t = self._step_episode[indices], self._step_t[indices]
        obs_rows = self._obs_starts[episode] + t
        rows = self._index(self._step_row[indices])
        return DelayedBatch(
            obs=self.observations[self._index(obs_rows)],
            action=self.actions[rows],
            reward=self.rewards[rows],
            next_obs=self.observations[self._index(obs_rows + 1)],
            terminated=self.terminated[rows],
            truncated=self.truncated[rows],
        )

    def sample(self, batch_size: int) -> DelayedBatch:
        return self.transitions(self.draw(batch_size))
