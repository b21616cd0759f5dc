"""Behaviour cloning baselines: `bc` on delayed observations s_{t-D} -> a_t (as in the paper), and
`bc-aug` on augmented states x_t -> a_t (not in the paper: what the representation alone buys).

Offline: a held-out share of the chosen demonstrations (whole episodes) is the validation set;
training stops when its loss has not improved for `patience` checks, and the best weights are
exported. The policy is then evaluated like every other: deterministic episodes in the delayed
environment on the validation seeds.
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from idrl import interrupt
from idrl.data.loader import DelayedDataset, choose_episodes, load_dataset
from idrl.data.manifest import content_checksum
from idrl.data.samplers import AugmentedSampler, DelayedSampler
from idrl.envs import task_spaces
from idrl.errors import IdrlError
from idrl.experts.teacher import actor_spec
from idrl.fileutil import release, write_text_atomic
from idrl.nets import SquashedGaussianActor
from idrl.policy import ActorPolicy, save_policy
from idrl.provenance import git_commit, hardware, software_versions
from idrl.train.evaluate import evaluate
from idrl.train.logger import RunLogger
from idrl.train.loop import VALIDATION_SEED, prepare_run_dir
from idrl.train.updates import gradient_step


@dataclass(frozen=True)
class BCConfig:
    """A behaviour-cloning run; saved as config.json."""

    dataset: str
    augmented: bool = False  # False: bc on s_{t-D}; True: bc-aug on x_t
    n_traj: int | None = None
    seed: int = 0
    loss: str = "nll"  # "nll": Gaussian likelihood of the squashed policy; "mse": on the mean action
    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    batch_size: int = 256
    max_updates: int = 50_000
    check_every: int = 500
    patience: int = 10
    validation_fraction: float = 0.1
    eval_episodes: int = 10
    threads: int = 1

    def budget(self, env_id: str) -> int:  # env_id: one signature with the other trainers' configs
        """The updates it trains for at most (early stopping may end it sooner)."""
        return self.max_updates


def train_bc(config: BCConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """Clone the dataset's actions; return result.json's content. Runs are short: no resume."""
    if resume:
        raise IdrlError("bc runs take minutes and do not resume: start it again without --resume")
    if config.loss not in ("nll", "mse"):
        raise IdrlError(f"--loss must be nll or mse, got {config.loss!r}")
    commit = git_commit()
    data = load_dataset(config.dataset)
    episodes = choose_episodes(data.num_episodes, config.n_traj, seed=config.seed)
    if len(episodes) < 2:
        raise IdrlError("bc needs at least 2 demonstrations (one is held out for validation)")
    n_val = max(1, round(len(episodes) * config.validation_fraction))
    order = np.random.default_rng(config.seed).permutation(episodes)
    val_eps, train_eps = np.sort(order[:n_val]), np.sort(order[n_val:])
    run_dir = Path(run_dir)
    prepare_run_dir(run_dir, config, resume=False, dataset_path=str(data.path))
    try:
        return _fit(config, data, episodes, train_eps, val_eps, run_dir, progress, commit)
    finally:
        release(run_dir)


def _fit(
    config: BCConfig,
    data: DelayedDataset,
    episodes: np.ndarray,
    train_eps: np.ndarray,
    val_eps: np.ndarray,
    run_dir: Path,
    progress: bool,
    commit: str,
) -> dict:
    """The clone itself, in the claimed `run_dir`: early stopping on the held-out episodes' loss."""
    meta = data.meta
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)

    def sampler(eps: np.ndarray, seed: int) -> AugmentedSampler | DelayedSampler:
        return (
            AugmentedSampler(data, episodes=eps, seed=seed)
            if config.augmented
            else DelayedSampler(data, episodes=eps, seed=seed)
        )

    train, val = sampler(train_eps, config.seed), sampler(val_eps, config.seed + 1)
    val_batch = val.transitions(np.arange(val.num_transitions))

    def inputs(batch: object) -> torch.Tensor:
        return batch.x if config.augmented else batch.obs

    _, action_space = task_spaces(meta.env_id)
    low, high = action_space.low.astype(np.float32), action_space.high.astype(np.float32)
    obs_dim = inputs(val_batch).shape[1]
    observation = "augmented" if config.augmented else "delayed"
    name = "bc-aug" if config.augmented else "bc"
    spec = actor_spec(name, meta.env_id, meta.delay, observation, obs_dim, data.act_dim, config.hidden, low, high,
                      meta.pre_actions.value)  # fmt: skip
    actor = SquashedGaussianActor(obs_dim, data.act_dim, config.hidden, torch.tensor(low), torch.tensor(high))
    opt = torch.optim.Adam(actor.parameters(), lr=config.lr, fused=True)

    def loss_of(batch: object) -> torch.Tensor:
        x, a = inputs(batch), batch.action
        if config.loss == "nll":
            return -actor.log_prob(x, a).mean()
        return ((actor.mean_action(x) - a) ** 2).sum(-1).mean()

    logger = RunLogger(run_dir)
    best, best_state, since_best, started = (
        float("inf"),
        copy.deepcopy(actor.state_dict()),
        0,
        time.perf_counter(),
    )
    bar = tqdm(
        total=config.max_updates,
        unit="upd",
        disable=not progress,
        desc=f"{name} {meta.env_id} D={meta.delay}",
    )
    updates = 0
    with interrupt.cooperative():
        while updates < config.max_updates and since_best < config.patience:
            interrupt.check()
            loss = loss_of(train.sample(config.batch_size))
            gradient_step(opt, loss)
            updates += 1
            bar.update()
            if updates % config.check_every == 0:
                with torch.no_grad():
                    val_loss = loss_of(val_batch).item()
                logger.log(updates, **{"train/loss": loss.item(), "validation/loss": val_loss})
                if val_loss < best:
                    best, best_state, since_best = val_loss, copy.deepcopy(actor.state_dict()), 0
                else:
                    since_best += 1
                bar.set_postfix(val=f"{val_loss:.3f}", refresh=False)
    bar.close()
    actor.load_state_dict(best_state)
    policy = ActorPolicy(spec, actor)
    save_policy(policy, run_dir / "policy")
    result_eval = evaluate(
        policy, meta.env_id, meta.delay, config.eval_episodes, VALIDATION_SEED, meta.pre_actions
    )
    logger.log(updates, **{"eval/return": result_eval.mean, "eval/return_std": result_eval.std})
    logger.close()
    result = {
        "algo": name,
        "env_id": meta.env_id,
        "delay": meta.delay,
        "dataset": data.name,
        "dataset_checksum": content_checksum(data),
        "n_traj": len(episodes),
        "train_episodes": len(train_eps),
        "validation_episodes": len(val_eps),
        "updates": updates,
        "best_validation_loss": best,
        "final_validation_return": result_eval.mean,
        "final_validation_return_std": result_eval.std,
        "expert_return": meta.return_mean,
        "seed": config.seed,
        "wall_s": time.perf_counter() - started,
        "git_commit": commit,
        "hardware": hardware(),
        "software": software_versions(),
    }
    write_text_atomic(run_dir / "result.json", json.dumps(result, indent=2))
    return result
