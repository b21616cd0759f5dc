"""Seedable, torch-ready samplers of transitions from a `DelayedDataset`.

* `AugmentedSampler`: (x_t, a_t, r_t, x_{t+1}, terminated, truncated) with x the augmented state for
  any delay D' >= the dataset's delay D (an older observation can always be used; a shorter delay
  would need states the data never recorded, and is refused).
* `DelayedSampler`: (o_t, a_t, r_t, o_{t+1}, ...) with o_t = s_{t-D}, for the baselines on
  delayed observations.

Both index within one episode only (a transition never crosses an episode boundary), keep
termination and time-limit truncation apart, and build x_t with the index functions and `augment`
of `idrl.delay`: the same ones the environment wrapper uses online. Nothing is copied D-fold: x_t is
gathered per batch from the flat observations and one padded copy of the actions (x_t and
x_{t+1} share one window of D + 1 actions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from idrl.data.loader import DelayedDataset
from idrl.delay import action_window, augment, check_delay, observed_index
from idrl.errors import IdrlError

INDEX = np.int32  # per-transition row indices: half the memory of int64, accepted by index_select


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
    """The shared part: which steps may be drawn, the generator, and the per-step arrays.

    Arrays stay in the loader's dtypes and are shared, not copied, on the CPU; each batch is cast
    to `dtype` after gathering, which keeps memory at about one copy of the data.
    """

    def __init__(
        self,
        data: DelayedDataset,
        episodes: Sequence[int] | np.ndarray | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.data = data
        self.episodes = (
            np.arange(data.num_episodes) if episodes is None else np.asarray(episodes, dtype=np.int64)
        )
        if self.episodes.size == 0 or self.episodes.min() < 0 or self.episodes.max() >= data.num_episodes:
            raise IdrlError(f"episode indices must lie in [0, {data.num_episodes})")
        self.device, self.dtype = torch.device(device), dtype
        self.rng = np.random.default_rng(seed)
        self._obs_starts = data.obs_starts[self.episodes]
        self.observations = self._shared(data.observations)
        self.actions = self._shared(data.actions)
        self.rewards = self._shared(data.rewards)
        self.terminated = self._shared(data.terminations)
        self.truncated = self._shared(data.truncations)
        lengths = data.lengths[self.episodes]
        # For every drawable step: its episode (a position in self.episodes) and its t.
        episode = np.repeat(np.arange(len(self.episodes), dtype=INDEX), lengths)
        t = np.arange(int(lengths.sum()), dtype=INDEX)
        t -= np.repeat((np.cumsum(lengths) - lengths).astype(INDEX), lengths)
        self._step_row = data.step_starts[self.episodes].astype(INDEX)[episode] + t
        self._prepare(episode, t)

    def _prepare(self, episode: np.ndarray, t: np.ndarray) -> None:
        """Precompute the subclass's per-transition rows (so a batch costs a few gathers)."""
        raise NotImplementedError

    def _shared(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).to(self.device)

    def _index(self, rows: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(rows)).to(self.device)

    def _gather(self, source: torch.Tensor, rows: torch.Tensor, cast: bool = True) -> torch.Tensor:
        out = source.index_select(0, rows)
        return out.to(self.dtype) if cast and out.dtype != self.dtype else out

    def _step_fields(self, indices: np.ndarray) -> dict[str, torch.Tensor]:
        rows = self._index(self._step_row[indices])
        return {
            "action": self._gather(self.actions, rows),
            "reward": self._gather(self.rewards, rows),
            "terminated": self._gather(self.terminated, rows, cast=False),
            "truncated": self._gather(self.truncated, rows, cast=False),
        }

    @property
    def num_transitions(self) -> int:
        return len(self._step_row)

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
        # o_k = s_max(k-D,0), so s_max(t-D',0) = o_max(t-(D'-D),0): the observation index shifts by D'-D.
        self._shift = self.delay - data.delay
        super().__init__(data, episodes, seed, device, dtype)

    def _prepare(self, episode: np.ndarray, t: np.ndarray) -> None:
        data, delay = self.data, self.delay
        lengths = data.lengths[self.episodes]
        self._ext_starts = (np.cumsum(lengths + delay) - (lengths + delay)).astype(INDEX)
        ext = np.zeros((int((lengths + delay).sum()), data.act_dim), dtype=data.actions.dtype)
        pre = data.pre_actions[self.episodes]
        for i, e in enumerate(self.episodes):  # per episode, not per step: slices, no temporaries
            start, row, length = self._ext_starts[i], data.step_starts[e], data.lengths[e]
            ext[start + self._shift : start + delay] = pre[i]  # older slots than the data's D stay zero
            ext[start + delay : start + delay + length] = data.actions[row : row + length]
        self.ext_actions = self._shared(ext)
        # Row k of this view is action_window(k, D + 1) = e[k : k + D + 1], without a copy: x_t and
        # x_{t+1} share D of their D + 1 actions, so one window row serves both.
        rows, width = ext.shape
        self._windows = self.ext_actions.as_strided((rows - delay, delay + 1, width), (width, width, 1))
        obs_starts = self._obs_starts.astype(INDEX)[episode]
        self._window_row = self._ext_starts[episode] + t
        self._x_row = obs_starts + observed_index(t, self._shift)
        self._next_x_row = obs_starts + observed_index(t + 1, self._shift)

    def _states(self, episode: np.ndarray, t: np.ndarray) -> torch.Tensor:
        """x_t for positions `episode` (into self.episodes) and steps `t`, from first principles."""
        obs_rows = self._obs_starts[episode] + observed_index(t, self._shift)
        act_rows = self._ext_starts[episode][..., None] + action_window(t, self.delay)
        state = self._gather(self.observations, self._index(obs_rows))
        window = self._gather(self.ext_actions, self._index(act_rows.reshape(-1)))
        return augment(state, window.reshape(len(t), self.delay, self.data.act_dim))

    def transitions(self, indices: np.ndarray) -> AugmentedBatch:
        """The transitions with the given indices in [0, num_transitions)."""
        n, delay = len(indices), self.delay
        rows = self._index(np.concatenate([self._x_row[indices], self._next_x_row[indices]]))
        states = self._gather(self.observations, rows)
        windows = self._gather(self._windows, self._index(self._window_row[indices]))
        return AugmentedBatch(
            x=augment(states[:n], windows[:, :delay]),
            next_x=augment(states[n:], windows[:, 1:]),
            **self._step_fields(indices),
        )

    def sample(self, batch_size: int) -> AugmentedBatch:
        return self.transitions(self.draw(batch_size))

    def episode_states(self, position: int) -> torch.Tensor:
        """x_0 .. x_T of the episode at `position` in `self.episodes`: (T+1, |S| + D'|A|)."""
        length = int(self.data.lengths[self.episodes[position]])
        return self._states(np.full(length + 1, position), np.arange(length + 1))


class DelayedSampler(_Sampler):
    """Delayed-observation transitions (o_t, a_t, r_t, o_{t+1}), o_t = s_{t-D}, for the baselines."""

    def _prepare(self, episode: np.ndarray, t: np.ndarray) -> None:
        self._obs_row = self._obs_starts.astype(INDEX)[episode] + t

    def transitions(self, indices: np.ndarray) -> DelayedBatch:
        n = len(indices)
        rows = self._obs_row[indices]
        obs = self._gather(self.observations, self._index(np.concatenate([rows, rows + 1])))
        return DelayedBatch(obs=obs[:n], next_obs=obs[n:], **self._step_fields(indices))

    def sample(self, batch_size: int) -> DelayedBatch:
        return self.transitions(self.draw(batch_size))
