"""The invariant: x_t rebuilt offline from a dataset equals, bit for bit, what the wrapper gave online."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import IP, PENDULUM
from helpers import collect_both

from idrl.data.loader import load_dataset
from idrl.data.samplers import AugmentedSampler
from idrl.delay import PreActions
from idrl.envs import make_env
from idrl.errors import IdrlError


@pytest.mark.parametrize("pre", list(PreActions))
@pytest.mark.parametrize("delay", [0, 1, 5, 25])
def test_offline_augmented_states_equal_online(delay: int, pre: PreActions) -> None:
    episodes, path = collect_both(IP, delay, 30, pre)
    if delay >= 5:
        assert any(ep.length < delay for ep in episodes)  # episodes shorter than D are covered
    data = load_dataset(path)
    sampler = AugmentedSampler(data, dtype=torch.float64)
    for i, ep in enumerate(episodes):
        online = ep.augmented
        offline = sampler.episode_states(i).numpy()
        assert offline.dtype == online.dtype and np.array_equal(offline, online), f"episode {i}"
    # Every transition, through the batch path: x_t and x_{t+1} from the same episode.
    batch = sampler.transitions(np.arange(sampler.num_transitions))
    starts = np.concatenate([[0], np.cumsum([ep.length for ep in episodes])])
    for i, ep in enumerate(episodes):
        rows = slice(starts[i], starts[i + 1])
        np.testing.assert_array_equal(batch.x[rows].numpy(), ep.augmented[:-1])
        np.testing.assert_array_equal(batch.next_x[rows].numpy(), ep.augmented[1:])
        np.testing.assert_array_equal(batch.action[rows].numpy(), ep.actions)
        np.testing.assert_array_equal(batch.terminated[rows].numpy(), ep.terminations)


def test_long_episodes_with_time_limits() -> None:
    """200-step Pendulum episodes end by truncation: flags stay distinct and x_t still matches."""
    episodes, path = collect_both(PENDULUM, 25, 3, PreActions.RANDOM)
    data = load_dataset(path)
    sampler = AugmentedSampler(data, dtype=torch.float64)
    for i, ep in enumerate(episodes):
        np.testing.assert_array_equal(sampler.episode_states(i).numpy(), ep.augmented)
    assert data.truncations.sum() == 3 and not data.terminations.any()
    assert np.all(data.truncations[data.step_starts + data.lengths - 1])


@pytest.mark.parametrize("base, target", [(0, 3), (2, 5), (5, 25)])
def test_longer_delay_rebuilt_equals_that_delay_online(base: int, target: int) -> None:
    """x_t for D' > D from a delay-D dataset equals a delay-D' wrapper replaying the same actions."""
    episodes, path = collect_both(PENDULUM, base, 2, PreActions.ZEROS)
    sampler = AugmentedSampler(load_dataset(path), delay=target, dtype=torch.float64)
    for i, ep in enumerate(episodes):
        env = make_env(PENDULUM, target, observation="augmented")
        x, _ = env.reset(seed=ep.seed)
        online = [x] + [env.step(a)[0] for a in ep.actions]
        np.testing.assert_array_equal(sampler.episode_states(i).numpy(), np.stack(online))


def test_shorter_delay_is_refused() -> None:
    _, path = collect_both(IP, 5, 3)
    with pytest.raises(IdrlError, match="cannot rebuild delay 2"):
        AugmentedSampler(load_dataset(path), delay=2)


def test_true_states_only_through_the_oracle() -> None:
    episodes, path = collect_both(IP, 5, 5)
    data = load_dataset(path)
    assert not hasattr(data, "states")
    states = data.oracle_states()
    for i, ep in enumerate(episodes):
        o = data.obs_starts[i]
        np.testing.assert_array_equal(states[o : o + ep.length + 1], ep.states)


def test_recover_environment_gives_the_delayed_env() -> None:
    import minari

    _, _ = collect_both(IP, 5, 3, dataset_id="test/recover-v0")
    dataset = minari.load_dataset("test/recover-v0")
    env = dataset.recover_environment()
    assert isinstance(env, gym.Wrapper) and env.get_wrapper_attr("delay") == 5
    first = next(dataset.iterate_episodes())
    assert first.observations.shape[1] == 4 and "state" in first.infos
