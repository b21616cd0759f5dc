"""The task registry and `make_env`: which environments idrl knows, and how a delayed one is built."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym

from idrl.delay import ObservationDelay, ObservationMode, PreActions, check_delay

DEFAULT_TASK = "InvertedPendulum-v4"


@dataclass(frozen=True)
class Task:
    """A benchmark task of the paper, with its default training budget in environment steps."""

    env_id: str
    train_steps: int


TASKS: dict[str, Task] = {
    t.env_id: t
    for t in (
        Task("InvertedPendulum-v4", 100_000),
        Task("Hopper-v4", 1_000_000),
        Task("HalfCheetah-v4", 1_000_000),
        Task("Walker2d-v4", 1_000_000),
        Task("Ant-v4", 1_000_000),
    )
}


def train_steps(env_id: str) -> int:
    """The paper's off-policy budget for `env_id` in environment steps; 1M for a task it does not
    list (Pendulum-v1, say), as for its MuJoCo tasks but InvertedPendulum."""
    return TASKS[env_id].train_steps if env_id in TASKS else 1_000_000


def check_env_id(env_id: str) -> str:
    """Return `env_id` if Gymnasium knows it; otherwise `IdrlError` naming the paper's tasks.

    Besides the paper's MuJoCo tasks any registered environment with Box spaces works (Pendulum-v1,
    say; the delay wrapper checks the spaces), which keeps quick experiments and tests cheap.
    """
    from idrl.errors import IdrlError

    if env_id not in gym.registry:
        known = ", ".join(TASKS)
        raise IdrlError(f"unknown environment {env_id!r}; the paper's tasks are: {known}")
    return env_id


def make_env(
    env_id: str,
    delay: int,
    observation: str = ObservationMode.DELAYED.value,
    pre_actions: str = PreActions.ZEROS.value,
) -> gym.Env:
    """`gym.make(env_id)` under a constant observation delay (see `idrl.delay`)."""
    check_env_id(env_id)
    check_delay(delay)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the v4 MuJoCo tasks warn that they are out of date
        env = gym.make(env_id)
    return ObservationDelay(env, delay, observation=observation, pre_actions=pre_actions)


def task_spaces(env_id: str) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The undelayed task's observation and action spaces (the env is built and closed at once)."""
    with make_env(env_id, 0) as env:
        return env.observation_space, env.action_space


def env_factory(
    env_id: str, delay: int, observation: str = "delayed", pre_actions: str = "zeros"
) -> Callable[[], gym.Env]:
    """A factory for vector environments (a closure: fine for SyncVectorEnv and forked AsyncVectorEnv)."""
    check_env_id(env_id)
    check_delay(delay)

    def factory() -> gym.Env:
        return make_env(env_id, delay, observation=observation, pre_actions=pre_actions)

    return factory
