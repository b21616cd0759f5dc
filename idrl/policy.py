"""Policies that can act in a delayed environment, and the exported policy format.

A policy file is a folder with ``policy.json`` (what the policy is for: task, delay, pre-episode
action convention, observation mode, architecture) and ``model.safetensors`` (the weights). Loading
it needs neither pickle nor the training code: `load_policy(path)`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import gymnasium as gym
import numpy as np
import torch
from safetensors.torch import load_file, save_file

from idrl.delay import ObservationMode, check_delay, parse_pre_actions
from idrl.errors import IdrlError
from idrl.nets import BELIEFS, BeliefActor, SquashedGaussianActor

POLICY_FORMAT_VERSION = 1
SPEC_FILE = "policy.json"
WEIGHTS_FILE = "model.safetensors"


class Policy(Protocol):
    """What `idrl collect` needs of a policy: a name, a hash, its input, and batched actions."""

    name: str
    checkpoint_hash: str | None
    observation: ObservationMode

    def act(self, obs: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """Actions for a batch of observations; `rngs` holds one generator per row (its episode's)."""
        ...


class RandomPolicy:
    """Uniform actions from each episode's own generator, so a dataset does not depend on batching."""

    name = "random"
    checkpoint_hash = None
    observation = ObservationMode.DELAYED

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self.low, self.high = action_space.low, action_space.high

    def act(self, obs: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        return np.stack([rng.uniform(self.low, self.high) for rng in rngs]).astype(self.low.dtype)


class ZeroPolicy:
    """The constant zero action: the floor a learned policy must clear to have learned anything."""

    name = "zero-action"
    checkpoint_hash = None
    observation = ObservationMode.DELAYED

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self.shape, self.dtype = action_space.shape, action_space.dtype

    def act(self, obs: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        return np.zeros((len(obs), *self.shape), dtype=self.dtype)


@dataclass(frozen=True)
class PolicySpec:
    """What a saved policy is for and how to rebuild its network."""

    name: str
    env_id: str
    delay: int
    pre_actions: str
    observation: str
    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    format_version: int = POLICY_FORMAT_VERSION
    # Observation normalisation the policy was trained with (PPO's running statistics), applied as
    # clip((obs - mean) / std, -clip, clip) before the network; None: raw observations.
    obs_mean: tuple[float, ...] | None = None
    obs_std: tuple[float, ...] | None = None
    obs_clip: float = 10.0
    # A belief the actor computes from its augmented input (`idrl.nets.BeliefActor`): "rollout",
    # a one-step dynamics model of `belief_hidden` rolled over the pending actions, "direct", one
    # MLP of `belief_hidden` predicting the window at once, or "transformer", a causal transformer of
    # `belief_hidden` blocks (`idrl.nets.BELIEFS`); None: plain actor.
    belief: str | None = None
    belief_hidden: tuple[int, ...] = ()

    @staticmethod
    def from_dict(raw: dict) -> PolicySpec:
        fields = {**raw, "hidden": tuple(raw["hidden"]), "belief_hidden": tuple(raw.get("belief_hidden", ()))}
        fields["action_low"], fields["action_high"] = tuple(raw["action_low"]), tuple(raw["action_high"])
        for key in ("obs_mean", "obs_std"):
            if fields.get(key) is not None:
                fields[key] = tuple(fields[key])
        return PolicySpec(**fields)

    def normalise(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's input: the observation, normalised as in training when the spec says so."""
        if self.obs_mean is None:
            return obs
        mean, std = torch.tensor(self.obs_mean), torch.tensor(self.obs_std)
        return ((obs - mean) / std).clamp(-self.obs_clip, self.obs_clip)


class ActorPolicy:
    """A squashed-Gaussian actor acting with its mean action."""

    def __init__(
        self, spec: PolicySpec, actor: SquashedGaussianActor, checkpoint_hash: str | None = None
    ) -> None:
        self.spec = spec
        self.actor = actor.eval()
        self.name = spec.name
        self.checkpoint_hash = checkpoint_hash
        self.observation = ObservationMode(spec.observation)
        self.env_id, self.delay = spec.env_id, spec.delay

    @staticmethod
    def build(spec: PolicySpec) -> ActorPolicy:
        low = torch.tensor(spec.action_low, dtype=torch.float32)
        high = torch.tensor(spec.action_high, dtype=torch.float32)
        if spec.belief is None:
            return ActorPolicy(
                spec, SquashedGaussianActor(spec.obs_dim, spec.act_dim, spec.hidden, low, high)
            )
        if (
            spec.belief not in BELIEFS
            or spec.observation != ObservationMode.AUGMENTED.value
            or spec.delay < 1
        ):
            raise ValueError(
                f"belief {spec.belief!r} needs one of {', '.join(BELIEFS)}, augmented observations and a delay"
            )
        state_dim = spec.obs_dim - spec.delay * spec.act_dim
        actor = BeliefActor(
            spec.obs_dim,
            state_dim,
            spec.act_dim,
            spec.delay,
            spec.hidden,
            spec.belief_hidden,
            low,
            high,
            belief=spec.belief,
        )
        return ActorPolicy(spec, actor)

    @torch.no_grad()
    def act(self, obs: np.ndarray, rngs: Sequence[np.random.Generator] = ()) -> np.ndarray:
        action = self.actor.mean_action(self.spec.normalise(torch.as_tensor(obs, dtype=torch.float32)))
        return action.numpy().astype(np.float32)


def save_policy(policy: ActorPolicy, path: str | Path) -> Path:
    """Write the policy folder (spec and weights), replacing it only once both are complete."""
    from idrl.fileutil import atomic_dir

    path = Path(path)
    with atomic_dir(path, replace=True) as tmp:
        save_file({k: v.contiguous() for k, v in policy.actor.state_dict().items()}, str(tmp / WEIGHTS_FILE))
        (tmp / SPEC_FILE).write_text(json.dumps(asdict(policy.spec), indent=2))
    return path


def load_policy(path: str | Path) -> ActorPolicy:
    """Load a policy folder (or its policy.json) written by `save_policy`; `IdrlError` if unusable."""
    path = Path(path).expanduser()
    folder = path.parent if path.name == SPEC_FILE else path
    spec_file, weights_file = folder / SPEC_FILE, folder / WEIGHTS_FILE
    if not spec_file.is_file() or not weights_file.is_file():
        raise IdrlError(f"no policy at {path}: expected a folder with {SPEC_FILE} and {WEIGHTS_FILE}")
    try:
        spec = PolicySpec.from_dict(json.loads(spec_file.read_text()))
        check_delay(spec.delay)
        parse_pre_actions(spec.pre_actions)
        policy = ActorPolicy.build(spec)
        policy.actor.load_state_dict(load_file(str(weights_file)))
    except (json.JSONDecodeError, TypeError, KeyError, ValueError, RuntimeError, OSError) as err:
        raise IdrlError(f"cannot read the policy at {folder}: {err}") from None
    policy.checkpoint_hash = hashlib.sha256(weights_file.read_bytes()).hexdigest()
    return policy
