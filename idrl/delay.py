"""The delay semantics of idrl, in one place.

Every component that turns a trajectory into what a delayed agent sees goes through this module:
the environment wrapper (online) and the dataset loader and samplers (offline) call the same index
functions and the same `augment`, so the two cannot disagree.

Conventions, for a constant observation delay D >= 0 (D = 0 is the undelayed task):

* **Delayed observation.** At step t the agent observes o_t = s_{max(t-D, 0)}: the reset state s_0
  is repeated for the first D steps, as in the VDPO / AD-RL reference wrapper (not zeros, as in
  Gymnasium's own ``DelayObservation``). Rewards, ``terminated`` and ``truncated`` are not delayed.
* **Augmented state.** x_t = (s_{t-D}, a_{t-D}, ..., a_{t-1}) as one flat vector: the delayed state
  first, then the D pending actions from oldest to newest, each action's dimensions contiguous;
  its size is |S| + D |A|. For t < D the state slot holds s_0.
* **Pre-episode actions.** For t < D the window reaches actions a_{-D}, ..., a_{-1} that were never
  taken. They follow one convention per run and per dataset, recorded in every dataset:
  ``zeros`` (the default, as in BPQL) or ``random`` (uniform in the action box, as in AD-SAC, drawn at
  reset from the wrapper's own generator seeded by the reset seed; the values are stored with each
  episode so that offline reconstruction equals what the agent saw). Rebuilding a larger delay
  D' > D from a dataset needs D' - D slots older than any stored one; they are zeros.
* **Extended action sequence.** Offline and online, actions are indexed in the extended sequence
  e = (a_{-D}, ..., a_{-1}, a_0, a_1, ...), where e[k] = a_{k-D}; the window of x_t is e[t : t+D].
"""

from __future__ import annotations

from enum import Enum
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from idrl.errors import IdrlError


class PreActions(str, Enum):
    """How the action slots before the first step (t < D) are filled."""

    ZEROS = "zeros"
    RANDOM = "random"


class ObservationMode(str, Enum):
    """What the wrapper returns as the observation."""

    DELAYED = "delayed"  # o_t = s_{t-D}
    AUGMENTED = "augmented"  # x_t = (s_{t-D}, a_{t-D..t-1})


def check_delay(delay: object) -> int:
    """Return `delay` as an int, or raise `IdrlError` if it is not a non-negative integer."""
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise IdrlError(f"delay must be a non-negative integer, got {delay!r}")
    return int(delay)


def parse_pre_actions(value: str | PreActions) -> PreActions:
    """The `PreActions` named by `value`, or `IdrlError` naming the valid choices."""
    try:
        return PreActions(value)
    except ValueError:
        choices = ", ".join(p.value for p in PreActions)
        raise IdrlError(
            f"unknown pre-episode action convention {value!r}; choose one of: {choices}"
        ) from None


def observed_index(t: Any, delay: int) -> Any:
    """Index of the state observed at step t: max(t - D, 0). Works on ints and integer arrays."""
    if isinstance(t, (int, np.integer)):
        return max(int(t) - delay, 0)
    return np.maximum(np.asarray(t) - delay, 0)


def action_window(t: Any, delay: int) -> np.ndarray:
    """Indices of a_{t-D}, ..., a_{t-1} in the extended action sequence: t, ..., t + D - 1.

    `t` may be an int (result shape (D,)) or an integer array (result shape t.shape + (D,)).
    """
    return np.asarray(t)[..., None] + np.arange(delay)


def augment(state: Any, window: Any) -> Any:
    """The flat augmented state from delayed states (..., S) and their action windows (..., D, A).

    The one definition of the layout, for numpy arrays (the wrapper) and torch tensors (samplers).
    """
    flat = window.reshape(*window.shape[:-2], window.shape[-2] * window.shape[-1])
    if isinstance(state, np.ndarray):
        return np.concatenate([state, flat.astype(np.result_type(state, flat), copy=False)], axis=-1)
    import torch  # only the samplers pass tensors; the wrapper stays torch-free

    return torch.cat([state, flat.to(state.dtype)], dim=-1)


def split_augmented(x: Any, state_dim: int, delay: int) -> tuple[Any, Any]:
    """The inverse of `augment`: delayed states (..., S) and action windows (..., D, A) of flat
    augmented states (..., S + D A), numpy arrays or torch tensors (views, no copies)."""
    state, flat = x[..., :state_dim], x[..., state_dim:]
    return state, flat.reshape(*flat.shape[:-1], delay, flat.shape[-1] // max(delay, 1))


def augmented_space(
    observation_space: gym.spaces.Box, action_space: gym.spaces.Box, delay: int
) -> gym.spaces.Box:
    """The Box of augmented states: the state's bounds, then the action bounds D times."""
    low = np.concatenate([observation_space.low, np.tile(action_space.low, delay)])
    high = np.concatenate([observation_space.high, np.tile(action_space.high, delay)])
    dtype = np.result_type(observation_space.dtype, action_space.dtype)
    return gym.spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)


def pre_episode_actions(
    convention: PreActions, delay: int, action_space: gym.spaces.Box, rng: np.random.Generator
) -> np.ndarray:
    """The D pre-episode actions a_{-D}, ..., a_{-1}, shape (D, |A|), in the action dtype.

    `rng` is used only by the random convention, so zero-filled runs consume no randomness.
    """
    shape = (delay, *action_space.shape)
    if convention is PreActions.ZEROS:
        return np.zeros(shape, dtype=action_space.dtype)
    return rng.uniform(action_space.low, action_space.high, size=shape).astype(action_space.dtype)


class DelayLine:
    """The online delay state of one episode: its recent states and its extended action sequence.

    It answers with the same `observed_index`, `action_window` and `augment` as the loader does.
    Only the rows that a future step can still see are kept, so memory stays O(D).
    """

    def __init__(self, delay: int) -> None:
        self.delay = check_delay(delay)
        self.t = 0
        self._offset = 0  # absolute index of the first kept state and of the first kept e[k]
        self._states: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._action_shape: tuple[int, ...] = ()
        self._pre_dtype = np.dtype(np.float32)

    def reset(self, state: np.ndarray, pre_actions: np.ndarray) -> None:
        """Start an episode at s_0 with the given (D, |A|) pre-episode actions."""
        if pre_actions.shape[0] != self.delay:
            raise ValueError(f"expected {self.delay} pre-episode actions, got {pre_actions.shape[0]}")
        self.t = 0
        self._offset = 0
        self._states = [np.array(state)]
        self._actions = [np.array(a) for a in pre_actions]
        self._action_shape = tuple(pre_actions.shape[1:])
        self._pre_dtype = pre_actions.dtype

    def push(self, action: np.ndarray, next_state: np.ndarray) -> None:
        """Record a_t and s_{t+1}, advancing to step t + 1."""
        self._actions.append(np.array(action, dtype=self._pre_dtype))
        self._states.append(np.array(next_state))
        self.t += 1
        oldest_needed = observed_index(self.t, self.delay)
        if oldest_needed - self._offset > 2 * self.delay + 64:  # drop rows no step can see again
            drop = oldest_needed - self._offset
            del self._states[:drop]
            del self._actions[:drop]
            self._offset += drop

    def observation(self) -> np.ndarray:
        """o_t = s_{max(t-D, 0)}."""
        return self._states[observed_index(self.t, self.delay) - self._offset]

    def augmented(self) -> np.ndarray:
        """x_t = (s_{t-D}, a_{t-D}, ..., a_{t-1})."""
        window = [self._actions[k - self._offset] for k in action_window(self.t, self.delay)]
        actions = np.stack(window) if window else np.zeros((0, *self._action_shape), self._pre_dtype)
        return augment(self.observation(), actions)


class ObservationDelay(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A constant observation delay of D steps (D = 0: identity), the reference semantics.

    The observation is o_t (``observation="delayed"``) or x_t (``"augmented"``). ``info["state"]``
    always holds the true current state s_t, for training that may use it (AD-SAC's auxiliary critic)
    and for analysis; ``info["pre_actions"]`` at reset holds the (D, |A|) pre-episode actions.
    It records its constructor arguments, so Minari's ``recover_environment`` rebuilds it, and it
    works inside Gymnasium vector environments.
    """

    def __init__(
        self,
        env: gym.Env,
        delay: int,
        observation: str = ObservationMode.DELAYED.value,
        pre_actions: str = PreActions.ZEROS.value,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, delay=delay, observation=observation, pre_actions=pre_actions
        )
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.observation_space, gym.spaces.Box) or not isinstance(
            env.action_space, gym.spaces.Box
        ):
            raise IdrlError("the observation delay needs Box observation and action spaces")
        self.delay = check_delay(delay)
        try:
            self.mode = ObservationMode(observation)
        except ValueError:
            raise IdrlError(
                f"unknown observation mode {observation!r}; use 'delayed' or 'augmented'"
            ) from None
        self.pre_actions = parse_pre_actions(pre_actions)
        if self.mode is ObservationMode.AUGMENTED:
            self.observation_space = augmented_space(env.observation_space, env.action_space, self.delay)
        self._line = DelayLine(self.delay)
        self._rng = np.random.default_rng()

    def _observe(self) -> np.ndarray:
        if self.mode is ObservationMode.AUGMENTED:
            return self._line.augmented()
        return self._line.observation().copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        state, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            # A stream of its own: drawing pre-episode actions must not shift the task's randomness.
            self._rng = np.random.default_rng([seed, 0x1D41])
        pre = pre_episode_actions(self.pre_actions, self.delay, self.env.action_space, self._rng)
        self._line.reset(state, pre)
        return self._observe(), {**info, "state": np.array(state), "pre_actions": pre}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        state, reward, terminated, truncated, info = self.env.step(action)
        self._line.push(np.asarray(action), state)
        return self._observe(), reward, terminated, truncated, {**info, "state": np.array(state)}
