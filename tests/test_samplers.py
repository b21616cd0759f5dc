"""Samplers: seeded, within episodes, the right fields; episode subsets chosen reproducibly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import IP
from helpers import collect_both

from idrl.data.loader import choose_episodes, load_dataset
from idrl.data.samplers import AugmentedSampler, DelayedSampler
from idrl.errors import IdrlError


@pytest.fixture
def data():
    _, path = collect_both(IP, 3, 40)
    return load_dataset(path)


def test_same_seed_same_batches(data) -> None:
    a, b, c = (AugmentedSampler(data, seed=s) for s in (1, 1, 2))
    ba, bb, bc = a.sample(64), b.sample(64), c.sample(64)
    assert torch.equal(ba.x, bb.x) and not torch.equal(ba.x, bc.x)
    assert ba.x.dtype == torch.float32 and ba.x.shape == (64, 4 + 3)


def test_delayed_sampler_gives_delayed_observations(data) -> None:
    batch = DelayedSampler(data, dtype=torch.float64).transitions(np.arange(data.num_steps))
    for e in range(data.num_episodes):
        o, s, t = data.obs_starts[e], data.step_starts[e], data.lengths[e]
        np.testing.assert_array_equal(batch.obs[s : s + t].numpy(), data.observations[o : o + t])
        np.testing.assert_array_equal(batch.next_obs[s : s + t].numpy(), data.observations[o + 1 : o + t + 1])
    np.testing.assert_array_equal(batch.reward.numpy(), data.rewards)


def test_subsets_are_reproducible_and_nested() -> None:
    small, large = choose_episodes(1000, 10, seed=4), choose_episodes(1000, 100, seed=4)
    assert np.array_equal(small, choose_episodes(1000, 10, seed=4))
    assert set(small) <= set(large) and len(set(large)) == 100
    assert not np.array_equal(small, choose_episodes(1000, 10, seed=5))
    with pytest.raises(IdrlError, match="--n-traj"):
        choose_episodes(10, 11)


def test_sampling_stays_inside_the_chosen_episodes(data) -> None:
    chosen = choose_episodes(data.num_episodes, 3, seed=0)
    sampler = AugmentedSampler(data, episodes=chosen, dtype=torch.float64)
    assert sampler.num_transitions == int(data.lengths[chosen].sum())
    allowed = {
        tuple(sampler.episode_states(i)[t].tolist()) for i in range(3) for t in range(data.lengths[chosen[i]])
    }
    batch = sampler.sample(200)
    assert all(tuple(row.tolist()) in allowed for row in batch.x)


def test_public_api() -> None:
    import idrl

    for name in idrl.__all__:
        assert getattr(idrl, name) is not None
