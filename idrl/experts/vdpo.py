"""The VDPO delayed expert: a delayed policy distilled from the delay-free teacher, with a belief.

VDPO (Wu et al. 2024) trains a delay-free reference policy and a delayed policy that imitates it:
the delayed policy acts on x_t = (s_{t-D}, a_{t-D..t-1}) in the delayed environment and is cloned
toward the reference's action distribution at the true state s_t, which the simulator knows. A
belief model of s_{t-D+1..t} given x_t shapes its representation.

This implementation, and where it departs from the reference code (see docs/experts.md):

* the reference policy is the shipped SAC teacher, trained once per task and shared by all delays,
  so a delayed expert costs a distillation, not a new RL run;
* the belief (`VDPOConfig.belief`) is the reference's causal transformer (``transformer``,
  `idrl.nets.TransformerBelief`, `belief_hidden` (256, 256, 256) for the reference's size), or one of
  three lighter models, far cheaper on a CPU: ``head``, an MLP head on the policy's trunk predicting s_{t-D+1}, ..., s_t
  (MSE), trained jointly with the policy on KL + belief loss (enough for InvertedPendulum and
  Hopper); ``rollout``, a one-step dynamics model rolled over the pending actions
  (`idrl.nets.RolloutBelief`, trained on its errors over the first `belief_horizon` steps of
  the window, one by default: results/bench-belief-horizon.md weighs the cost of longer horizons
  against their error); or ``direct``, one MLP predicting the whole window from x_t
  (`idrl.nets.DirectBelief`, trained on all D steps, nothing compounds; results/bench-belief-direct.md
  measures it against the rollout model on HalfCheetah D=10). All but the head are part of
  the exported actor: it sees their predicted s_t beside x_t, and, as the reference's transformer,
  only their own loss trains them;
* the policy loss is the closed-form KL(pi_D(.|x_t) || pi_teacher(.|s_t)) between the pre-tanh
  Gaussians, as in the reference: every `update_every` environment steps, `updates` gradient steps
  on replayed data collected by the delayed policy itself (sampled actions);
* the teacher may be trained with state noise (`TeacherConfig.state_noise`, ``--teacher-noise``):
  its actor acts and learns on s + noise, its critics on the true s, so that it acts well on an
  estimate of the state as the belief gives one, and the delayed policy imitates a target that
  asks less of its belief (docs/experts.md marks the shipped teachers trained so);
* the networks run on `VDPOConfig.device` (``--device``; CUDA untested here, no GPU was lent; a run
  resumes exactly on the CPU, where torch's generator is checkpointed), the environment on the CPU;
* the reference's quirks are not copied: episodes are reset with distinct seeds, and the executed
  action is the delayed policy's own.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from idrl.delay import augmented_space, check_delay
from idrl.device import resolve_device
from idrl.envs import task_spaces
from idrl.errors import IdrlError
from idrl.experts.teacher import TeacherConfig, actor_spec, teacher_loop, train_teacher
from idrl.experts.zoo import restore_teacher
from idrl.nets import BELIEFS
from idrl.policy import ActorPolicy, PolicySpec, load_policy
from idrl.threads import check_threads
from idrl.train.loop import EnvStep, LoopConfig, prepare_run_dir, run_loop
from idrl.train.updates import gradient_step


@dataclass(frozen=True)
class VDPOConfig:
    """A VDPO distillation run; saved as config.json."""

    env_id: str
    delay: int
    teacher: str  # the teacher's policy folder
    steps: int = 200_000
    seed: int = 0
    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    batch_size: int = 256
    update_every: int = 1_000
    updates: int = 1_000
    belief: str = "head"  # "head", "rollout", "direct" or "transformer" (see the module docstring)
    # the belief model's layer widths (transformer: one per block)
    belief_hidden: tuple[int, ...] = (256, 256)
    belief_horizon: int = 1  # the rollout steps its loss trains on (1: one-step errors; up to D)
    belief_weight: float = 1.0
    belief_scale_rows: int = 20_000  # rows drawn to set the rollout or direct model's scales each round
    eval_every: int = 10_000
    eval_episodes: int = 10
    checkpoint_every: int = 20_000
    threads: int = 1
    stop_at: float | None = None  # finish once the validation return reaches this (e.g. the paper's expert)
    device: str = "auto"  # "auto": CUDA when available, else the CPU (the transformer belief wants a GPU)


def gaussian_kl(
    mean_p: torch.Tensor, log_std_p: torch.Tensor, mean_q: torch.Tensor, log_std_q: torch.Tensor
) -> torch.Tensor:
    """KL(p || q) of diagonal Gaussians, summed over action dimensions."""
    var_p, var_q = (2 * log_std_p).exp(), (2 * log_std_q).exp()
    return (log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5).sum(-1)


class VDPOAgent:
    """Collects with the delayed policy, distils the teacher into it every `update_every` steps."""

    def __init__(
        self, config: VDPOConfig, teacher: ActorPolicy, spec: PolicySpec, obs_dim: int, device: torch.device
    ) -> None:
        self.config, self.spec, self.obs_dim, self.device = config, spec, obs_dim, device
        self.teacher = copy.deepcopy(teacher.actor).to(device)
        self.actor = ActorPolicy.build(spec).actor.train().to(device)
        # the head belief is a training aid only; the others are part of the exported actor
        self.belief_head = (
            nn.Linear(config.hidden[-1], max(config.delay, 1) * obs_dim).to(device)
            if config.belief == "head"
            else None
        )
        params = [*self.actor.parameters(), *(self.belief_head.parameters() if self.belief_head else ())]
        self.opt = torch.optim.Adam(params, lr=config.lr, fused=True)
        self.size = 0  # every step is kept: the budget is small enough
        self.x = np.zeros((config.steps, spec.obs_dim), dtype=np.float32)
        self.targets = np.zeros(
            (config.steps, max(config.delay, 1) * obs_dim), dtype=np.float32
        )  # s_{t-D+1..t}
        self._states: list[np.ndarray] = []  # this episode's true states so far

    def begin_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self._states = [info["state"]]

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(obs[None], dtype=torch.float32, device=self.device)
            return self.actor.sample(x)[0][0].cpu().numpy()

    def observe(self, step: EnvStep) -> None:
        t, delay = len(self._states) - 1, max(self.config.delay, 1)
        window = [self._states[max(t - delay + j, 0)] for j in range(1, delay + 1)]
        self.x[self.size], self.targets[self.size] = step.obs, np.concatenate(window)
        self.size += 1
        self._states.append(step.info["state"])

    def update(self, step: int, rng: np.random.Generator) -> dict[str, float] | None:
        cfg = self.config
        if step % cfg.update_every:
            return None
        if self.belief_head is None:
            self._set_belief_scale(rng)
        for _ in range(cfg.updates):
            idx = rng.integers(0, self.size, size=cfg.batch_size)
            x, target = (torch.from_numpy(a[idx]).to(self.device) for a in (self.x, self.targets))
            true_state = target[:, -self.obs_dim :]  # s_t
            with torch.no_grad():
                mean_t, log_std_t = self.teacher.distribution_params(true_state)
            if self.belief_head is None:
                with torch.no_grad():
                    predicted = self.actor.belief.predict(x)[:, -1]  # s_t as the policy will see it
                features = self.actor.features_given(x, predicted)
                horizon = cfg.belief_horizon if cfg.belief == "rollout" else None  # the others: the window
                belief = self.actor.belief.loss(x, target, horizon)
            else:
                features = self.actor.features(x)
                belief = ((self.belief_head(features) - target) ** 2).mean()
            mean, log_std = self.actor.head(features)
            kl = gaussian_kl(mean, log_std, mean_t, log_std_t).mean()
            loss = kl + cfg.belief_weight * belief
            gradient_step(self.opt, loss)
        return {"kl": kl.item(), "belief_mse": belief.item()}

    def _set_belief_scale(self, rng: np.random.Generator) -> None:
        """The belief model's scales from a sample of the data so far (it grows as the policy improves)."""
        idx = rng.integers(0, self.size, size=min(self.size, self.config.belief_scale_rows))
        self.actor.belief.fit_scale(
            *(torch.from_numpy(a[idx]).to(self.device) for a in (self.x, self.targets))
        )

    def policy(self) -> ActorPolicy:
        return ActorPolicy(self.spec, copy.deepcopy(self.actor).cpu())

    def state_dict(self) -> dict[str, object]:
        return {
            "actor": self.actor.state_dict(),
            **({"belief_head": self.belief_head.state_dict()} if self.belief_head else {}),
            "optim": self.opt.state_dict(),
            "x": torch.from_numpy(self.x[: self.size].copy()),
            "targets": torch.from_numpy(self.targets[: self.size].copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        if self.belief_head is not None:
            self.belief_head.load_state_dict(state["belief_head"])
        self.opt.load_state_dict(state["optim"])
        self.size = len(state["x"])
        self.x[: self.size], self.targets[: self.size] = state["x"].numpy(), state["targets"].numpy()


def vdpo_loop(config: VDPOConfig) -> LoopConfig:
    """The distillation's loop in the delayed environment (`IdrlError` on a bad budget or period)."""
    check_delay(config.delay)
    if config.belief != "head" and config.belief not in BELIEFS:
        raise IdrlError(f"unknown belief {config.belief!r}; choose head, {', '.join(BELIEFS)}")
    if config.belief != "head" and config.delay < 1:
        raise IdrlError(f"the {config.belief} belief needs a delay of at least 1")
    if config.belief == "transformer" and len(set(config.belief_hidden)) != 1:
        raise IdrlError("--belief-hidden of the transformer belief is one width per block, e.g. 256,256,256")
    if config.belief == "rollout" and not 1 <= config.belief_horizon <= config.delay:
        raise IdrlError(f"--belief-horizon must lie in 1..{config.delay} (the delay)")
    if config.belief != "rollout" and config.belief_horizon != 1:
        raise IdrlError("--belief-horizon applies to the rollout belief only: add --belief rollout")
    resolve_device(config.device)
    return LoopConfig(
        env_id=config.env_id, delay=config.delay, observation="augmented", pre_actions="zeros", steps=config.steps,
        seed=config.seed, eval_every=config.eval_every, eval_episodes=config.eval_episodes,
        checkpoint_every=config.checkpoint_every, log_every=config.update_every, stop_at=config.stop_at,
    )  # fmt: skip


def train_vdpo(config: VDPOConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Distil (or resume distilling) the delayed expert for (task, delay) in `run_dir`."""
    teacher = load_policy(config.teacher)
    if teacher.spec.env_id != config.env_id or teacher.spec.delay != 0:
        raise IdrlError(f"{config.teacher} is not a delay-free teacher for {config.env_id}")
    run_dir = Path(run_dir)
    loop = vdpo_loop(config)
    prepare_run_dir(run_dir, config, resume)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    observation_space, action_space = task_spaces(config.env_id)
    space = augmented_space(observation_space, action_space, config.delay)
    obs_dim, low, high = observation_space.shape[0], action_space.low, action_space.high
    act_dim = action_space.shape[0]
    own = config.belief != "head"  # a belief of the actor's own, exported with it
    spec = actor_spec(
        "vdpo", config.env_id, config.delay, "augmented", space.shape[0], act_dim, config.hidden, low, high,
        belief=config.belief if own else None, belief_hidden=config.belief_hidden if own else (),
    )  # fmt: skip
    agent = VDPOAgent(config, teacher, spec, obs_dim, resolve_device(config.device))
    return run_loop(agent, loop, run_dir, resume, progress, desc=f"vdpo {config.env_id} D={config.delay}")


def train_expert(
    teacher: TeacherConfig, vdpo: VDPOConfig, root: Path, resume: bool = False, progress: bool = True
) -> tuple[Path, dict]:
    """`idrl expert train`: the task's teacher in root/<task>/teacher-s<seed> (restored from the
    shipped teachers, or trained, or resumed from its checkpoint, unless finished), then the VDPO
    expert in root/<task>/vdpo[-<belief>][-h<horizon>][-tnoise<x>]-d<D>-s<seed> distilled from its best policy (`vdpo.teacher` is set
    here). Both configs are checked before either trains, so a bad VDPO option fails at once, not
    after hours of teacher training."""
    task_dir = Path(root) / teacher.env_id.lower()
    teacher_dir = task_dir / teacher.run_name
    vdpo = replace(vdpo, teacher=str(teacher_dir / "best"))
    teacher_loop(teacher)  # each raises IdrlError on a bad option
    vdpo_loop(vdpo)
    check_threads(vdpo.threads)
    restored = restore_teacher(teacher.env_id, teacher.seed, teacher_dir, state_noise=teacher.state_noise)
    if restored and progress:
        print(
            f"teacher: the shipped {teacher.env_id} teacher (seed {teacher.seed}), restored into {teacher_dir}"
        )
    if not (teacher_dir / "result.json").exists():
        train_teacher(
            teacher, teacher_dir, resume=(teacher_dir / "checkpoint.pt").exists(), progress=progress
        )
    name = "vdpo" if vdpo.belief == "head" else f"vdpo-{vdpo.belief}"  # the default keeps its old name
    if vdpo.belief_horizon != 1:
        name += f"-h{vdpo.belief_horizon}"
    if teacher.state_noise:
        name += f"-tnoise{teacher.state_noise:g}"
    run_dir = task_dir / f"{name}-d{vdpo.delay}-s{vdpo.seed}"
    return run_dir, train_vdpo(vdpo, run_dir, resume=resume, progress=progress)
