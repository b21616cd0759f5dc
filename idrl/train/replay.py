"""The replay buffer of the online trainers, with n-step returns folded in at insertion."""

from __future__ import annotations

from collections import deque

import numpy as np
import torch


class ReplayBuffer:
    """A ring buffer of transitions (obs, action, R, next_obs, done, discount) for one environment.

    With n-step returns, each stored row holds R = sum_{i<k} gamma^i r_{t+i}, the observation k steps
    later, done = whether the episode truly terminated within those k steps, and discount = gamma^k,
    with k = n, or fewer at an episode's end. Time-limit truncation is not termination: the target
    bootstraps from the last observation (the correct treatment; the reference treats it as terminal).
    """

    def __init__(
        self, capacity: int, obs_dim: int, act_dim: int, n_step: int = 1, gamma: float = 0.99
    ) -> None:
        self.capacity, self.n_step, self.gamma = capacity, n_step, gamma
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.dones = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self.size = 0
        self.cursor = 0
        self._pending: deque[tuple[np.ndarray, np.ndarray, float, np.ndarray, bool]] = deque()

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Record one environment step; rows are written once their n-step return is known."""
        self._pending.append((obs, action, float(reward), next_obs, terminated))
        if terminated or truncated:
            while self._pending:
                self._emit()
        elif len(self._pending) == self.n_step:
            self._emit()

    def _emit(self) -> None:
        ret, discount = 0.0, 1.0
        for _, _, reward, _, _ in self._pending:
            ret += discount * reward
            discount *= self.gamma
        obs, action = self._pending[0][0], self._pending[0][1]
        _, _, _, last_next, terminated = self._pending[-1]
        i = self.cursor
        self.obs[i], self.actions[i], self.rewards[i], self.next_obs[i] = obs, action, ret, last_next
        self.dones[i], self.discounts[i] = float(terminated), discount
        self.cursor = (self.cursor + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self._pending.popleft()

    def sample(
        self, batch_size: int, rng: np.random.Generator, device: torch.device
    ) -> dict[str, torch.Tensor]:
        idx = rng.integers(0, self.size, size=batch_size)
        fields = {
            "obs": self.obs,
            "action": self.actions,
            "reward": self.rewards,
            "next_obs": self.next_obs,
            "done": self.dones,
            "discount": self.discounts,
        }
        return {k: torch.from_numpy(v[idx]).to(device) for k, v in fields.items()}

    def state_dict(self) -> dict[str, object]:
        """Everything needed to resume; only valid between episodes (nothing pending)."""
        if self._pending:
            raise RuntimeError("checkpoint the replay buffer between episodes only")
        n = self.size
        return {
            "size": n,
            "cursor": self.cursor,
            **{
                k: torch.from_numpy(getattr(self, k)[:n].copy())
                for k in ("obs", "next_obs", "actions", "rewards", "dones", "discounts")
            },
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        n = int(state["size"])
        self.size, self.cursor = n, int(state["cursor"])
        for k in ("obs", "next_obs", "actions", "rewards", "dones", "discounts"):
            getattr(self, k)[:n] = state[k].numpy()
