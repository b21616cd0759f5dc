"""IDRL (the paper's Algorithm 1): off-policy adversarial IRL on augmented states, optimised by AD-SAC.

The same trainer runs two relatives, so that all three share one discriminator, one policy
optimiser, one replay and one loop (`IDRLConfig.algo`):

* ``idrl``: discriminator and actor on x^D, AD-SAC with the auxiliary state x^tau;
* ``idrl-noaux``: the ablation of the auxiliary delay: the same on x^D, with plain SAC (critics on x^D);
* ``dac``: DAC (Kostrikov et al.) on delayed observations, the paper's baseline: discriminator on
  (s_{t-D}, a_t) and SAC acting on s_{t-D}.

Per environment step, after `learning_starts`: one discriminator step on an expert batch of
augmented transitions (x_t, a_t) rebuilt from the dataset against a replay batch, then one AD-SAC
step whose rewards the frozen discriminator computes afresh for the sampled batch. The
environment's own reward is never used (only logged as the evaluation return).

True terminations lead into DAC's absorbing state (on by default, `ADSACConfig.absorbing`): the
terminal row's next state is the absorbing state, an (absorbing, zero action, absorbing) row
follows, critics and discriminator see an indicator input, and the expert batches carry one such
row per terminated expert episode. Time-limit ends bootstrap as usual.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from idrl.data.loader import DelayedDataset, load_dataset
from idrl.data.samplers import AugmentedBatch, AugmentedSampler, DelayedSampler
from idrl.delay import DelayLine, augmented_space, check_delay
from idrl.device import resolve_device
from idrl.envs import task_spaces, train_steps
from idrl.errors import IdrlError
from idrl.experts.teacher import actor_spec
from idrl.policy import ActorPolicy, PolicySpec
from idrl.train.adsac import ADSAC, ADSACConfig, SequenceReplay
from idrl.train.discriminator import Discriminator, DiscriminatorConfig
from idrl.train.loop import EnvStep, run_imitation, start_imitation


@dataclass(frozen=True)
class Variant:
    observation: str  # what the discriminator and the actor see: "augmented" x^D or "delayed" s_{t-D}
    auxiliary: bool  # AD-SAC's auxiliary actor and critics on x^tau, or plain SAC


ALGOS = {
    "idrl": Variant("augmented", True),
    "idrl-noaux": Variant("augmented", False),
    "dac": Variant("delayed", False),
}


@dataclass(frozen=True)
class IDRLConfig:
    """An IDRL run; saved as config.json, from which it can be repeated."""

    dataset: str
    algo: str = "idrl"  # "idrl", "idrl-noaux" or "dac" (see the module docstring)
    n_traj: int | None = None  # None: every trajectory of the dataset
    steps: int | None = None  # None: the paper's budget (100k InvertedPendulum, 1M others)
    seed: int = 0
    aux_delay: int = 0  # tau; 0: the true current state
    eval_every: int = 5_000
    eval_episodes: int = 10
    checkpoint_every: int = 20_000
    threads: int = 1
    device: str = "auto"  # "auto": CUDA when available, else the CPU
    bf16: bool = False  # bfloat16 autocast of the updates (AMX on this CPU); parameters stay float32
    adsac: ADSACConfig = field(default_factory=ADSACConfig)
    disc: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)

    def budget(self, env_id: str) -> int:
        """The environment steps it trains for on `env_id`, its default resolved."""
        return train_steps(env_id) if self.steps is None else self.steps


class IDRLAgent:
    """Collects in the delayed environment with pi^D; trains discriminator then AD-SAC each step."""

    def __init__(
        self,
        config: IDRLConfig,
        expert: AugmentedSampler | DelayedSampler,
        spec: PolicySpec,
        obs_dim: int,
        device: torch.device,
    ) -> None:
        cfg = config.adsac
        self.device = device
        self.config, self.expert, self.spec = config, expert, spec
        act_dim, tau = spec.act_dim, config.aux_delay
        self.auxiliary = cfg.auxiliary
        tau_dim = obs_dim + tau * act_dim if cfg.auxiliary else 0
        self.low, self.high = (
            np.asarray(spec.action_low, np.float32),
            np.asarray(spec.action_high, np.float32),
        )
        self.adsac = ADSAC(spec.obs_dim, tau_dim, act_dim, self.low, self.high, cfg)
        self.absorbing = cfg.absorbing
        self.disc = Discriminator(spec.obs_dim + int(cfg.absorbing), act_dim, config.disc)
        data, chosen = expert.data, expert.episodes
        ends = data.step_starts[chosen] + data.lengths[chosen] - 1
        self._expert_absorbing = (
            int(data.terminations[ends].sum()) if cfg.absorbing else 0
        )  # one row per ending
        self.adsac.to(device)
        self.disc.to(device)
        self.replay = SequenceReplay(cfg.buffer_size, spec.obs_dim, tau_dim, act_dim)
        self.line = DelayLine(tau)  # x^tau from the true states the simulator reports
        self._pre = np.zeros((tau, act_dim), np.float32)

    def _log_pi(self, x: torch.Tensor, a: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor | None:
        """log pi^D(a|x) for the AIRL form's logit (None in the logit form); 0 on absorbing rows unless
        `disc.absorbing_log_pi` is "policy" (see DiscriminatorConfig)."""
        if self.disc.config.form != "airl":
            return None
        log_pi = self.adsac.actor.log_prob(x, a)
        if self.disc.config.absorbing_log_pi == "zero":
            log_pi = log_pi.masked_fill(absorbing > 0, 0.0)
        return log_pi

    def _disc_x(self, x: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, absorbing[:, None]], dim=-1) if self.absorbing else x

    def _expert_batch(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Expert (x, a, absorbing flag); absorbing rows in proportion to the terminated episodes."""
        batch = self.expert.sample(batch_size)
        x = batch.x if isinstance(batch, AugmentedBatch) else batch.obs
        action, flag = batch.action, torch.zeros(batch_size, device=self.device)
        if self._expert_absorbing:
            share = self._expert_absorbing / (self.expert.num_transitions + self._expert_absorbing)
            rows = torch.from_numpy(self.expert.rng.random(batch_size) < share).to(self.device)
            x, action = x.masked_fill(rows[:, None], 0.0), action.masked_fill(rows[:, None], 0.0)
            flag = rows.float()
        return x, action, flag

    def begin_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.line.reset(info["state"], self._pre)

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator) -> np.ndarray:
        if step < self.config.adsac.learning_starts:
            return rng.uniform(self.low, self.high).astype(np.float32)
        with torch.no_grad():
            x = torch.as_tensor(obs[None], dtype=torch.float32, device=self.device)
            return self.adsac.actor.sample(x)[0][0].cpu().numpy()

    def observe(self, step: EnvStep) -> None:
        tau = {}  # without the auxiliary: no x^tau columns, no delay line to keep
        if self.auxiliary:
            tau["x_tau"] = self.line.augmented()
            self.line.push(step.action, step.info["state"])
        if step.terminated and self.absorbing:  # into the absorbing state, which then loops on itself
            self.replay.add(x=step.obs, action=step.action, next_absorbing=1.0, **tau)
            self.replay.add(absorbing=1.0, next_absorbing=1.0, end=True)
            return
        if self.auxiliary:
            tau["next_x_tau"] = self.line.augmented()
        self.replay.add(
            x=step.obs,
            action=step.action,
            next_x=step.next_obs,
            terminated=float(step.terminated),
            end=step.terminated or step.truncated,
            **tau,
        )

    def update(self, step: int, rng: np.random.Generator) -> dict[str, float] | None:
        cfg = self.config.adsac
        if step < cfg.learning_starts:
            return None
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.config.bf16):
            return self._update(step, rng)

    def _update(self, step: int, rng: np.random.Generator) -> dict[str, float]:
        cfg = self.config.adsac
        metrics = self.discriminator_step(rng)
        batch, valid = self.replay.windows(
            self.replay.sample_rows(cfg.batch_size, rng), cfg.n_step, self.device
        )
        metrics.update(self.adsac.update(batch, valid, self.reward, step, rng))
        return metrics

    def discriminator_step(self, rng: np.random.Generator) -> dict[str, float]:
        """One discriminator step: an expert batch against a replay batch, log pi from the actor now."""
        batch_size = self.config.adsac.batch_size
        x_e, a_e, flag_e = self._expert_batch(batch_size)
        rows, _ = self.replay.windows(self.replay.sample_rows(batch_size, rng), 1, self.device)
        x_p, a_p, flag_p = rows["x"][:, 0], rows["action"][:, 0], rows["absorbing"][:, 0]
        with torch.no_grad():  # both batches in one pass of the actor
            log_pi = self._log_pi(torch.cat([x_e, x_p]), torch.cat([a_e, a_p]), torch.cat([flag_e, flag_p]))
        lp_e, lp_p = (None, None) if log_pi is None else log_pi.split([len(x_e), len(x_p)])
        return self.disc.update(
            (self._disc_x(x_e, flag_e), a_e, lp_e), (self._disc_x(x_p, flag_p), a_p, lp_p)
        )

    def reward(self, x: torch.Tensor, action: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
        """The frozen discriminator's reward of replay rows (x^D, a, absorbing flag), as AD-SAC asks."""
        return self.disc.reward(self._disc_x(x, absorbing), action, self._log_pi(x, action, absorbing))

    def policy(self) -> ActorPolicy:
        return ActorPolicy(self.spec, copy.deepcopy(self.adsac.actor).cpu())

    def state_dict(self) -> dict[str, object]:
        return {
            "model": self.adsac.state_dict(),
            "optim": self.adsac.optim_state(),
            "disc": self.disc.state_dict(),
            "disc_optim": self.disc.opt.state_dict(),
            "replay": self.replay.state_dict(),
            "expert_rng": self.expert.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.adsac.load_state_dict(state["model"])
        self.adsac.load_optim_state(state["optim"])
        self.disc.load_state_dict(state["disc"])
        self.disc.opt.load_state_dict(state["disc_optim"])
        self.replay.load_state_dict(state["replay"])
        self.expert.rng.bit_generator.state = state["expert_rng"]


def make_agent(
    config: IDRLConfig, data: DelayedDataset, episodes: np.ndarray, device: torch.device
) -> IDRLAgent:
    """The agent of `config.algo` (with `config.steps` resolved) learning from `episodes` of `data`."""
    variant, meta = ALGOS[config.algo], data.meta
    sampler = AugmentedSampler if variant.observation == "augmented" else DelayedSampler
    expert = sampler(data, episodes=episodes, seed=config.seed, device=device)
    observation_space, action_space = task_spaces(meta.env_id)
    obs_dim, act_dim = observation_space.shape[0], action_space.shape[0]
    x_dim = (
        augmented_space(observation_space, action_space, meta.delay).shape[0]
        if variant.observation == "augmented"
        else obs_dim
    )
    spec = actor_spec(
        config.algo,
        meta.env_id,
        meta.delay,
        variant.observation,
        x_dim,
        act_dim,
        config.adsac.hidden,
        action_space.low,
        action_space.high,
        meta.pre_actions.value,
    )
    return IDRLAgent(config, expert, spec, obs_dim, device)


def train_idrl(config: IDRLConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) IDRL on `config.dataset` in `run_dir`; returns result.json's content."""
    if config.algo not in ALGOS:
        raise IdrlError(f"--algo must be one of {', '.join(ALGOS)} here, got {config.algo!r}")
    variant = ALGOS[config.algo]
    if config.aux_delay and variant.auxiliary is False:
        raise IdrlError(f"--aux-delay is AD-SAC's and applies to --algo idrl only, not {config.algo}")
    data = load_dataset(config.dataset)
    meta = data.meta
    delay = meta.delay
    if not 0 <= check_delay(config.aux_delay) < max(delay, 1):
        raise IdrlError(
            f"--aux-delay must lie in 0..{max(delay - 1, 0)} for a dataset with delay {delay}, got {config.aux_delay}"
        )
    adsac = replace(config.adsac, auxiliary=variant.auxiliary)  # the algorithm decides; saved as such
    config = IDRLConfig(
        **{**asdict(config), "steps": config.budget(meta.env_id), "adsac": adsac, "disc": config.disc}
    )
    device = resolve_device(config.device)
    run_dir = Path(run_dir)
    loop, episodes = start_imitation(config, data, variant.observation, run_dir, resume)
    agent = make_agent(config, data, episodes, device)
    return run_imitation(agent, config.algo, data, loop, run_dir, resume, progress, len(episodes))
