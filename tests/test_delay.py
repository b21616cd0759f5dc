"""The delay wrapper: what a delayed agent observes, step by step, against the undelayed task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import IP, PENDULUM

from idrl.delay import DelayLine, ObservationDelay, PreActions, augment, check_delay
from idrl.envs import make_env
from idrl.errors import IdrlError


def run_pair(env_id: str, delay: int, steps: int, pre: str = "zeros", seed: int = 3):
    """Step the delayed env and a plain twin with the same seed and actions; return both records."""
    delayed = make_env(env_id, delay, observation="augmented", pre_actions=pre)
    plain = gym.make(env_id)
    x, info = delayed.reset(seed=seed)
    s, _ = plain.reset(seed=seed)
    rng = np.random.default_rng(0)
    rec = {
        "x": [x],
        "s": [s],
        "info_state": [info["state"]],
        "r": [],
        "r0": [],
        "term": [],
        "term0": [],
        "a": [],
    }
    rec["pre"] = info["pre_actions"]
    for _ in range(steps):
        a = rng.uniform(delayed.action_space.low, delayed.action_space.high).astype(np.float32)
        x, r, term, trunc, info = delayed.step(a)
        s, r0, term0, trunc0, _ = plain.step(a)
        for k, v in (("x", x), ("s", s), ("info_state", info["state"]), ("r", r), ("r0", r0), ("a", a)):
            rec[k].append(v)
        rec["term"].append((term, trunc))
        rec["term0"].append((term0, trunc0))
        if term or trunc:
            break
    return rec


@pytest.mark.parametrize("delay", [0, 1, 3, 10])
def test_observation_is_state_delayed_and_s0_repeated(delay: int) -> None:
    rec = run_pair(PENDULUM, delay, 40)
    states = np.stack(rec["s"])
    obs_dim = states.shape[1]
    for t, x in enumerate(rec["x"]):
        np.testing.assert_array_equal(x[:obs_dim], states[max(t - delay, 0)])
    np.testing.assert_array_equal(np.stack(rec["info_state"]), states)  # info holds the true current state
    assert rec["r"] == rec["r0"] and rec["term"] == rec["term0"]  # rewards and flags are not delayed


@pytest.mark.parametrize("pre", ["zeros", "random"])
def test_augmented_layout_state_then_actions_oldest_first(pre: str) -> None:
    delay = 4
    rec = run_pair(PENDULUM, delay, 12, pre=pre)
    obs_dim, act_dim = rec["s"][0].shape[0], rec["a"][0].shape[0]
    extended = list(rec["pre"]) + rec["a"]  # e[k] = a_{k-D}
    for t, x in enumerate(rec["x"]):
        assert x.shape == (obs_dim + delay * act_dim,)
        window = np.stack(extended[t : t + delay])
        np.testing.assert_array_equal(x[obs_dim:].reshape(delay, act_dim), window)
    if pre == "zeros":
        assert not rec["pre"].any()
    else:
        space = make_env(PENDULUM, 0).action_space
        assert rec["pre"].any() and np.all(rec["pre"] >= space.low) and np.all(rec["pre"] <= space.high)


def test_random_pre_actions_follow_the_reset_seed_and_leave_the_task_alone() -> None:
    a = make_env(PENDULUM, 3, pre_actions="random")
    b = make_env(PENDULUM, 3, pre_actions="random")
    z = make_env(PENDULUM, 3)
    (oa, ia), (_, ib), (oz, _) = a.reset(seed=5), b.reset(seed=5), z.reset(seed=5)
    np.testing.assert_array_equal(ia["pre_actions"], ib["pre_actions"])
    np.testing.assert_array_equal(oa, oz)  # drawing pre-actions does not shift the task's randomness
    _, ic = a.reset(seed=6)
    assert not np.array_equal(ia["pre_actions"], ic["pre_actions"])


def test_delay_zero_is_the_identity() -> None:
    rec = run_pair(IP, 0, 50)
    np.testing.assert_array_equal(np.stack(rec["x"]), np.stack(rec["s"]))
    assert make_env(IP, 0, observation="augmented").observation_space == gym.make(IP).observation_space


def test_delay_line_matches_full_history_past_trimming() -> None:
    """Long episodes: the line drops old rows, yet answers as if it kept the whole history."""
    delay, steps = 3, 500
    rng = np.random.default_rng(1)
    states = rng.normal(size=(steps + 1, 2))
    actions = rng.normal(size=(steps, 1)).astype(np.float32)
    pre = rng.normal(size=(delay, 1)).astype(np.float32)
    line = DelayLine(delay)
    line.reset(states[0], pre)
    extended = np.concatenate([pre, actions])
    for t in range(steps + 1):
        expect = augment(states[max(t - delay, 0)], extended[t : t + delay])
        np.testing.assert_array_equal(line.augmented(), expect)
        if t < steps:
            line.push(actions[t], states[t + 1])
    assert len(line._states) < 2 * delay + 70  # memory stays O(D)


def test_works_inside_vector_envs() -> None:
    from idrl.envs import env_factory

    factory = env_factory(PENDULUM, 2, observation="augmented")
    for vec in (gym.vector.SyncVectorEnv([factory] * 2), gym.vector.AsyncVectorEnv([factory] * 2)):
        obs, info = vec.reset(seed=0)
        assert obs.shape == (2, 3 + 2 * 1) and info["state"].shape == (2, 3)
        for _ in range(3):
            obs, _, _, _, info = vec.step(np.full((2, 1), 0.5, dtype=np.float32))
        np.testing.assert_array_equal(obs[:, 3:], np.full((2, 2), 0.5))  # the last two actions
        vec.close()


def test_recorded_for_recover_environment() -> None:
    env = make_env(IP, 5, pre_actions="random")
    wrapper = env.spec.additional_wrappers[-1]
    assert wrapper.entry_point == "idrl.delay:ObservationDelay"
    assert wrapper.kwargs == {"delay": 5, "observation": "delayed", "pre_actions": "random"}
    assert isinstance(gym.make(env.spec), ObservationDelay)


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True, None])
def test_bad_delays_are_refused(bad: object) -> None:
    with pytest.raises(IdrlError, match="non-negative integer"):
        check_delay(bad)


def test_unknown_conventions_are_refused() -> None:
    with pytest.raises(IdrlError, match="zeros, random"):
        make_env(IP, 2, pre_actions="noise")
    with pytest.raises(IdrlError, match="observation mode"):
        make_env(IP, 2, observation="belief")
    assert PreActions("zeros") is PreActions.ZEROS
