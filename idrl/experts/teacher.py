"""The delay-free teacher: SAC on the true state, one per task, reused by every delay's VDPO expert.

A run folder holds ``config.json``, ``metrics.jsonl``, TensorBoard events in ``tb/``,
``checkpoint.pt`` (written between episodes, so a resumed run repeats the stopped one exactly;
resuming a finished run with a larger ``--steps`` continues it as if it had never stopped),
``policy/`` (the last actor), ``best/`` (the actor with the best validation return) and
``result.json``. Validation episodes use seeds of their own (`idrl.train.evaluate`); the figures a
card reports come from `evaluate` on yet other seeds, so no reported number was selected on.
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from idrl import interrupt
from idrl.envs import DEFAULT_TASK, TASKS, make_env
from idrl.errors import IdrlError
from idrl.policy import ActorPolicy, PolicySpec, save_policy
from idrl.train.checkpoint import load_checkpoint, restore_rng, rng_state, save_checkpoint
from idrl.train.evaluate import evaluate
from idrl.train.logger import RunLogger
from idrl.train.replay import ReplayBuffer
from idrl.train.sac import SAC, SACConfig

TRAIN_SEED_STRIDE = 1_000_000  # training episode i of seed s is reset with seed s * stride + i
VALIDATION_SEED = 1  # the periodic evaluation's seed set; reports use others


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

    @property
    def total_steps(self) -> int:
        if self.steps is not None:
            return self.steps
        return TASKS[self.env_id].train_steps if self.env_id in TASKS else 1_000_000

    @staticmethod
    def from_json(raw: dict) -> TeacherConfig:
        sac = SACConfig(**{**raw["sac"], "hidden": tuple(raw["sac"]["hidden"])})
        return TeacherConfig(**{**raw, "sac": sac})


def teacher_spec(
    config: TeacherConfig, obs_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray
) -> PolicySpec:
    return PolicySpec(
        name="sac-teacher",
        env_id=config.env_id,
        delay=0,
        pre_actions="zeros",
        observation="delayed",
        obs_dim=obs_dim,
        act_dim=act_dim,
        hidden=config.sac.hidden,
        action_low=tuple(float(x) for x in low),
        action_high=tuple(float(x) for x in high),
    )


def train_teacher(config: TeacherConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) a teacher in `run_dir`; returns the result written to result.json."""
    torch.set_num_threads(config.threads)
    run_dir = Path(run_dir)
    ckpt_path = run_dir / "checkpoint.pt"
    config_path = run_dir / "config.json"
    if resume:
        if not ckpt_path.exists():
            raise IdrlError(f"nothing to resume in {run_dir}: no checkpoint.pt; drop --resume to start")
        saved = TeacherConfig.from_json(json.loads(config_path.read_text()))
        if asdict(saved) != {**asdict(config), "steps": saved.steps}:
            raise IdrlError(
                f"{run_dir} was started with another config; resume with the same options (only --steps may change)"
            )
    elif ckpt_path.exists() or (run_dir / "result.json").exists():
        raise IdrlError(
            f"{run_dir} already holds a run: pass --resume to continue it, or choose another --out"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    config_path.write_text(json.dumps(asdict(config), indent=2))

    env = make_env(config.env_id, 0)
    low, high = env.action_space.low, env.action_space.high
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    cfg = config.sac
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    sac = SAC(obs_dim, act_dim, low, high, cfg)
    replay = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim, cfg.n_step, cfg.gamma)
    step, episode, best, wall = 0, 0, -np.inf, 0.0
    if resume:
        state = load_checkpoint(ckpt_path)
        sac.load_state_dict(state["model"])
        sac.load_optim_state(state["optim"])
        replay.load_state_dict(state["replay"])
        restore_rng(rng, state["rng"])
        step, episode, best, wall = state["step"], state["episode"], state["best"], state["wall_s"]
    logger = RunLogger(run_dir, resume_step=step if resume else None)
    spec = teacher_spec(config, obs_dim, act_dim, low, high)
    total = config.total_steps

    def checkpoint() -> None:
        save_checkpoint(
            {
                "model": sac.state_dict(),
                "optim": sac.optim_state(),
                "replay": replay.state_dict(),
                "rng": rng_state(rng),
                "step": step,
                "episode": episode,
                "best": best,
                "wall_s": wall + time.perf_counter() - started,
            },
            ckpt_path,
        )

    started = time.perf_counter()
    last_ckpt, ep_ret, ep_len, last_eval = step, 0.0, 0, float("nan")
    obs, _ = env.reset(seed=config.seed * TRAIN_SEED_STRIDE + episode)
    bar = tqdm(total=total, initial=step, unit="step", disable=not progress, desc=f"teacher {config.env_id}")
    with interrupt.cooperative():
        while step < total:
            interrupt.check()
            if step < cfg.learning_starts:
                action = rng.uniform(low, high).astype(np.float32)
            else:
                action = sac.act(obs[None])[0]
            next_obs, reward, terminated, truncated, _ = env.step(action)
            replay.add(obs, action, float(reward), next_obs, terminated, truncated)
            obs, ep_ret, ep_len, step = next_obs, ep_ret + float(reward), ep_len + 1, step + 1
            bar.update()
            if step >= cfg.learning_starts:
                metrics = sac.update(replay.sample(cfg.batch_size, rng, torch.device("cpu")), step)
                if step % 1000 == 0:
                    logger.log(step, **{f"train/{k}": v for k, v in metrics.items()})
            if step % config.eval_every == 0 or step == total:
                actor = ActorPolicy(spec, copy.deepcopy(sac.actor))
                result = evaluate(actor, config.env_id, 0, config.eval_episodes, seed=VALIDATION_SEED)
                last_eval = result.mean
                logger.log(step, **{"eval/return": result.mean, "eval/return_std": result.std})
                if result.mean > best:
                    best = result.mean
                    save_policy(actor, run_dir / "best")
                bar.set_postfix(eval=f"{last_eval:.1f}", ret=f"{ep_ret:.1f}", refresh=False)
            if terminated or truncated:
                logger.log(step, **{"train/episode_return": ep_ret, "train/episode_length": ep_len})
                episode += 1
                ep_ret, ep_len = 0.0, 0
                obs, _ = env.reset(seed=config.seed * TRAIN_SEED_STRIDE + episode)
                # Only between episodes: resuming then repeats the stopped run step for step.
                if step - last_ckpt >= config.checkpoint_every:
                    checkpoint()
                    last_ckpt = step
    bar.close()
    logger.close()
    save_policy(ActorPolicy(spec, copy.deepcopy(sac.actor)), run_dir / "policy")
    result = {
        "env_id": config.env_id,
        "steps": step,
        "seed": config.seed,
        "final_validation_return": last_eval,
        "best_validation_return": best,
        "wall_s": wall + time.perf_counter() - started,
    }
    (run_dir / "result.json").write_text(json.dumps(result, indent=2))
    return result
