"""The delay-free teacher: SAC on the true state, one per task, reused by every delay's VDPO expert."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from idrl.envs import DEFAULT_TASK, task_spaces, train_steps
from idrl.policy import ActorPolicy, PolicySpec
from idrl.train.loop import EnvStep, LoopConfig, prepare_run_dir, run_loop
from idrl.train.replay import ReplayBuffer
from idrl.train.sac import SAC, SACConfig


def noise_tag(state_noise: float) -> str:
    """The part of a teacher's folder names that tells its state noise ("" without one)."""
    return f"-noise{state_noise:g}" if state_noise else ""


@dataclass(frozen=True)
class TeacherConfig:
    """A teacher run; saved as config.json, from which the run can be repeated."""

    env_id: str = DEFAULT_TASK
    steps: int | None = None  # None: the task's default budget (idrl.envs.TASKS)
    seed: int = 0
    eval_every: int = 10_000
    eval_episodes: int = 10
    checkpoint_every: int = 20_000
    threads: int = 1
    sac: SACConfig = field(default_factory=SACConfig)
    # std of Gaussian noise on the actor's input, in units of each state dimension's std (0: none):
    # a teacher that acts well on an estimate of the state, as a delayed expert's belief gives it
    state_noise: float = 0.0

    @property
    def run_name(self) -> str:
        """Its folder's name under runs/experts/<task>: teacher-s<seed>, teacher-noise<x>-s<seed>."""
        return f"teacher{noise_tag(self.state_noise)}-s{self.seed}"

    @property
    def total_steps(self) -> int:
        return train_steps(self.env_id) if self.steps is None else self.steps


def actor_spec(
    name: str,
    env_id: str,
    delay: int,
    observation: str,
    obs_dim: int,
    act_dim: int,
    hidden: tuple[int, ...],
    low: np.ndarray,
    high: np.ndarray,
    pre_actions: str = "zeros",
    belief: str | None = None,
    belief_hidden: tuple[int, ...] = (),
) -> PolicySpec:
    """The exported-policy description of a squashed-Gaussian actor (with a belief, if named)."""
    return PolicySpec(
        name=name, env_id=env_id, delay=delay, pre_actions=pre_actions, observation=observation,
        obs_dim=obs_dim, act_dim=act_dim, hidden=hidden,
        action_low=tuple(float(x) for x in low), action_high=tuple(float(x) for x in high),
        belief=belief, belief_hidden=tuple(belief_hidden),
    )  # fmt: skip


class SACAgent:
    """Plain SAC as a loop agent: uniform actions until `learning_starts`, one update per step.

    With `state_noise` > 0 the actor acts and learns on s + state_noise * std * N(0, 1), std each
    state dimension's std in the latest replay batch, while the critics see the true s.
    """

    def __init__(self, sac: SAC, replay: ReplayBuffer, spec: PolicySpec, state_noise: float = 0.0) -> None:
        self.sac, self.replay, self.spec, self.state_noise = sac, replay, spec, state_noise
        self.low = np.asarray(spec.action_low, dtype=np.float32)
        self.high = np.asarray(spec.action_high, dtype=np.float32)
        self.state_std = torch.zeros(spec.obs_dim)  # set by the first update

    def begin_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        pass

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator) -> np.ndarray:
        if step < self.sac.config.learning_starts:
            return rng.uniform(self.low, self.high).astype(np.float32)
        if self.state_noise:
            noise = self.state_noise * self.state_std.numpy() * rng.standard_normal(obs.shape)
            obs = (obs + noise).astype(np.float32)
        return self.sac.act(obs[None])[0]

    def observe(self, step: EnvStep) -> None:
        self.replay.add(step.obs, step.action, step.reward, step.next_obs, step.terminated, step.truncated)

    def update(self, step: int, rng: np.random.Generator) -> dict[str, float] | None:
        cfg = self.sac.config
        if step < cfg.learning_starts:
            return None
        batch = self.replay.sample(cfg.batch_size, rng, torch.device("cpu"))
        if self.state_noise:
            self.state_std = batch["obs"].std(0)
            scale = self.state_noise * self.state_std
            batch["actor_obs"] = batch["obs"] + scale * torch.randn_like(batch["obs"])
            batch["actor_next_obs"] = batch["next_obs"] + scale * torch.randn_like(batch["next_obs"])
        return self.sac.update(batch, step)

    def policy(self) -> ActorPolicy:
        return ActorPolicy(self.spec, copy.deepcopy(self.sac.actor))

    def state_dict(self) -> dict[str, object]:
        return {
            "model": self.sac.state_dict(),
            "optim": self.sac.optim_state(),
            "replay": self.replay.state_dict(),
            **({"state_std": self.state_std} if self.state_noise else {}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.sac.load_state_dict(state["model"])
        self.sac.load_optim_state(state["optim"])
        self.replay.load_state_dict(state["replay"])
        if self.state_noise:
            self.state_std = state["state_std"]


def teacher_loop(config: TeacherConfig) -> LoopConfig:
    """The teacher's loop: delay-free, on the true state (`IdrlError` on a bad budget or period)."""
    return LoopConfig(
        env_id=config.env_id, delay=0, observation="delayed", pre_actions="zeros", steps=config.total_steps,
        seed=config.seed, eval_every=config.eval_every, eval_episodes=config.eval_episodes,
        checkpoint_every=config.checkpoint_every,
    )  # fmt: skip


def train_teacher(config: TeacherConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) a teacher in `run_dir`; returns the result written to result.json."""
    run_dir = Path(run_dir)
    loop = teacher_loop(config)
    prepare_run_dir(run_dir, config, resume)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    observation_space, action_space = task_spaces(config.env_id)
    low, high = action_space.low, action_space.high
    obs_dim, act_dim = observation_space.shape[0], action_space.shape[0]
    cfg = config.sac
    spec = actor_spec("sac-teacher", config.env_id, 0, "delayed", obs_dim, act_dim, cfg.hidden, low, high)
    agent = SACAgent(
        SAC(obs_dim, act_dim, low, high, cfg),
        ReplayBuffer(cfg.buffer_size, obs_dim, act_dim, cfg.n_step, cfg.gamma),
        spec,
        config.state_noise,
    )
    return run_loop(agent, loop, run_dir, resume, progress, desc=f"teacher {config.env_id}")
