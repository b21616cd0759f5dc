"""The one online loop: interact, update, evaluate, checkpoint, log. Every online trainer plugs an `Agent` in.

A run folder holds ``config.json`` (the full config: the run can be repeated from it),
``metrics.jsonl``, TensorBoard events in ``tb/``, ``checkpoint.pt``, ``policy/`` (the last
policy), ``best/`` (the best on validation seeds) and ``result.json``.

Checkpoints are written between episodes only, after the next episode's reset seed is fixed, so a
resumed run repeats the stopped one step for step (tested), and resuming a finished run with a
larger step budget continues it as if it had never stopped. A run given a target (`stop_at`)
finishes at the first evaluation whose validation return reaches it, so a budget is an upper bound,
not a cost. A first Ctrl-C or SIGTERM lets the episode under way finish, checkpoints there and stops
(KeyboardInterrupt); a second stops at once. Training episode i of seed s is reset with seed
``s * 1_000_000 + i``; validation episodes use the evaluator's own seeds, and reported
figures (expert cards) come from yet another seed set, so nothing reported was selected on.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from idrl import interrupt
from idrl.delay import parse_pre_actions
from idrl.envs import make_env
from idrl.errors import IdrlError
from idrl.fileutil import claim, release, write_text_atomic
from idrl.policy import ActorPolicy, save_policy
from idrl.provenance import git_commit, hardware, software_versions
from idrl.threads import check_threads
from idrl.train.checkpoint import load_checkpoint, restore_rng, rng_state, save_checkpoint
from idrl.train.evaluate import evaluate
from idrl.train.logger import RunLogger

TRAIN_SEED_STRIDE = 1_000_000
VALIDATION_SEED = 1  # the periodic evaluation's seed set; reports use others
RESUMABLE_CHANGES = ("steps", "stop_at")  # config fields a resumed run may change: when it stops


@dataclass(frozen=True, slots=True)
class EnvStep:
    """One environment step, as the loop hands it to its agent."""

    obs: np.ndarray  # what the agent acted on
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    info: dict[str, Any]  # the delayed environment's: ``info["state"]`` is the true state after the step


class Agent(Protocol):
    """What the loop needs of a trainer."""

    def begin_episode(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        """A new episode starts at `obs` (``info["state"]`` holds the true state)."""
        ...

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator) -> np.ndarray:
        """The exploration action for one observation."""
        ...

    def observe(self, step: EnvStep) -> None:
        """Record one environment step."""
        ...

    def update(self, step: int, rng: np.random.Generator) -> dict[str, float] | None:
        """Learn after environment step `step`; metrics to log, if any."""
        ...

    def policy(self) -> ActorPolicy:
        """A deterministic snapshot of the acting policy, for evaluation and export."""
        ...

    def state_dict(self) -> dict[str, object]: ...

    def load_state_dict(self, state: dict[str, object]) -> None: ...


@dataclass(frozen=True)
class LoopConfig:
    """Where and how long an agent interacts."""

    env_id: str
    delay: int
    observation: str  # "delayed" or "augmented", as the agent acts
    pre_actions: str
    steps: int
    seed: int
    eval_every: int
    eval_episodes: int
    checkpoint_every: int
    log_every: int = 1000
    stop_at: float | None = None  # finish at the first validation return at least this high

    def __post_init__(self) -> None:
        for name in ("steps", "eval_every", "eval_episodes", "checkpoint_every", "log_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                flag = "--" + name.replace("_", "-")
                raise IdrlError(f"{flag} must be a positive integer, got {value!r}")


def default_run_dir(
    runs: str | Path, algo: str, dataset: str, n_traj: int | None, seed: int, bf16: bool = False
) -> Path:
    """Where a training run lives unless told otherwise: the same for `idrl train` and a sweep's cell.
    bf16 runs get a folder of their own (`idrl+bf16`), beside the float32 run they are checked against."""
    name = str(dataset).rstrip("/").replace("://", "_").replace("/", "_")
    return Path(runs) / (algo + "+bf16" if bf16 else algo) / name / f"n{n_traj or 'all'}-s{seed}"


def _as_saved(value: Any) -> Any:
    """A config value as a run saved before some fields existed has it: nested configs as dicts, and
    the fields a config class lists in `PREDATED` at the value they had before they existed."""
    if not dataclasses.is_dataclass(value):
        return value
    out = {f.name: _as_saved(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return {**out, **getattr(type(value), "PREDATED", {})}


def config_defaults(cls: type) -> dict[str, Any]:
    """What a saved config of `cls` that lacks a field had there, as JSON: the field's default, or the
    value the class's `PREDATED` names for fields that changed the behaviour when they came; required
    fields absent."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            continue
        out[f.name] = _as_saved(value)
    out.update(getattr(cls, "PREDATED", {}))
    return json.loads(json.dumps(out))


def _with_defaults(saved: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """`saved` with the fields it predates filled in from `defaults` (nested configs too)."""
    out = dict(saved)
    for key, value in defaults.items():
        if key not in out:
            out[key] = value
        elif isinstance(value, dict) and isinstance(out[key], dict):
            out[key] = _with_defaults(out[key], value)
    return out


def prepare_run_dir(run_dir: Path, config: Any, resume: bool, **extra: Any) -> None:
    """Refuse a bad thread count, to clobber a run, to resume a different one or to join a folder
    another process trains in; claim the folder (`idrl.fileutil.claim`) and write config.json
    (`config` and `extra`).

    A run saved before a config field existed resumes as long as the field keeps its default value
    (what the run had); only the stopping rules (`RESUMABLE_CHANGES`) may differ otherwise.
    """
    check_threads(getattr(config, "threads", 1))
    ckpt = run_dir / "checkpoint.pt"
    config_json = json.loads(
        json.dumps({**dataclasses.asdict(config), **extra})
    )  # tuples as lists, as on disk
    if resume:
        if not ckpt.exists():
            raise IdrlError(f"nothing to resume in {run_dir}: no checkpoint.pt; drop --resume to start")
        saved = _with_defaults(
            json.loads((run_dir / "config.json").read_text()), config_defaults(type(config))
        )
        free = dict.fromkeys(RESUMABLE_CHANGES)
        if {**saved, **free} != {**config_json, **free}:
            raise IdrlError(
                f"{run_dir} was started with another config; resume with the same options (only --steps and --stop-at may change)"
            )
    elif ckpt.exists() or (run_dir / "result.json").exists():
        raise IdrlError(
            f"{run_dir} already holds a run: pass --resume to continue it, or choose another --out"
        )
    claim(run_dir)  # refused while another process trains here; released at the run's end
    write_text_atomic(run_dir / "config.json", json.dumps(config_json, indent=2))


def run_loop(
    agent: Agent,
    loop: LoopConfig,
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    desc: str = "train",
    on_eval: Callable[[int, float], dict[str, float]] | None = None,
) -> dict[str, Any]:
    """Run `agent` for `loop.steps` environment steps in `run_dir`; return result.json's content.
    The folder's claim (taken by `prepare_run_dir`) is released however the run ends."""
    try:
        return _run(agent, loop, run_dir, resume, progress, desc, on_eval)
    finally:
        release(run_dir)


def _run(
    agent: Agent,
    loop: LoopConfig,
    run_dir: Path,
    resume: bool,
    progress: bool,
    desc: str,
    on_eval: Callable[[int, float], dict[str, float]] | None,
) -> dict[str, Any]:
    commit = git_commit()  # the code of this run's start (a resumed run records the resuming code)
    pre_actions = parse_pre_actions(loop.pre_actions)
    env = make_env(loop.env_id, loop.delay, observation=loop.observation, pre_actions=pre_actions.value)
    rng = np.random.default_rng(loop.seed)
    step, episode, best, wall, segments = 0, 0, -np.inf, 0.0, []
    ckpt_path = run_dir / "checkpoint.pt"
    if resume:
        state = load_checkpoint(ckpt_path)
        step, episode, best, wall = state["step"], state["episode"], state["best"], state["wall_s"]
        # a checkpoint older than the segments: its steps so far as one, machine and code unknown
        segments = state.get("segments", [{"steps": [0, step], "wall_s": wall}])
        if step > loop.steps:
            raise IdrlError(f"{run_dir}'s checkpoint is at step {step}: resume with --steps {step} or more")
        agent.load_state_dict(state)
        restore_rng(rng, state["rng"])
        # a finished run resumed to go further is unfinished again: its old result would describe
        # another policy than best/ until the new one is written
        (run_dir / "result.json").unlink(missing_ok=True)
    logger = RunLogger(run_dir, resume_step=step if resume else None)
    started, first, cpu = time.perf_counter(), step, str(hardware()["cpu"])
    last_ckpt, ep_ret, ep_len = step, 0.0, 0

    def trained() -> list[dict[str, Any]]:
        """The run's training segments to now, each with its steps, wall time, CPU and code: a run
        resumed elsewhere spans machines (which time its steps differently) and commits."""
        now = {
            "steps": [first, step],
            "wall_s": time.perf_counter() - started,
            "cpu": cpu,
            "git_commit": commit,
        }
        return [*segments, now]

    eval_step, last_eval = state.get("last_eval", (-1, float("nan"))) if resume else (-1, float("nan"))
    metrics: dict[str, float] | None = None
    reached = False  # the validation return reached loop.stop_at
    rate_mark = [step, started]  # for the logged steps per second
    obs, info = env.reset(seed=loop.seed * TRAIN_SEED_STRIDE + episode)
    agent.begin_episode(obs, info)
    bar = tqdm(total=loop.steps, initial=step, unit="step", disable=not progress, desc=desc)

    def validate() -> float:
        """Evaluate the policy on the validation seeds, log it and keep it in best/ if it is the best
        (a stop requested meanwhile waits for the episode's end, and its checkpoint: see `evaluate`)."""
        nonlocal best
        policy = agent.policy()
        result = evaluate(policy, loop.env_id, loop.delay, loop.eval_episodes, VALIDATION_SEED, pre_actions)
        logger.log(step, **{"eval/return": result.mean, "eval/return_std": result.std})
        if result.mean > best:
            best = result.mean
            save_policy(policy, run_dir / "best")
        if on_eval:
            logger.log(step, **on_eval(step, result.mean))
        bar.set_postfix(eval=f"{result.mean:.1f}", ret=f"{ep_ret:.1f}", refresh=False)
        return result.mean

    with interrupt.cooperative():
        while step < loop.steps:
            action = agent.act(obs, step, rng)
            next_obs, reward, terminated, truncated, info = env.step(action)
            agent.observe(EnvStep(obs, action, float(reward), next_obs, terminated, truncated, info))
            obs, ep_ret, ep_len, step = next_obs, ep_ret + float(reward), ep_len + 1, step + 1
            bar.update()
            metrics = agent.update(step, rng) or metrics  # agents that update per rollout: the latest
            if metrics and step % loop.log_every == 0:
                rate = (step - rate_mark[0]) / max(time.perf_counter() - rate_mark[1], 1e-9)
                rate_mark[:] = [step, time.perf_counter()]
                logger.log(
                    step, **{f"train/{k}": v for k, v in metrics.items()}, **{"perf/steps_per_s": rate}
                )
                metrics = None
            if step % loop.eval_every == 0 or step == loop.steps:
                eval_step, last_eval = step, validate()
                if loop.stop_at is not None and last_eval >= loop.stop_at:
                    reached = True
                    break
            if terminated or truncated:
                logger.log(step, **{"train/episode_return": ep_ret, "train/episode_length": ep_len})
                episode += 1
                ep_ret, ep_len = 0.0, 0
                obs, info = env.reset(seed=loop.seed * TRAIN_SEED_STRIDE + episode)
                agent.begin_episode(obs, info)
                stop = interrupt.requested()
                if stop or step - last_ckpt >= loop.checkpoint_every:
                    save_checkpoint(
                        {
                            **agent.state_dict(),
                            "rng": rng_state(rng),
                            "step": step,
                            "episode": episode,
                            "best": best,
                            "last_eval": (eval_step, last_eval),
                            "wall_s": wall + time.perf_counter() - started,
                            "segments": trained(),
                        },
                        ckpt_path,
                    )
                    last_ckpt = step
                if stop:
                    bar.close()
                    raise KeyboardInterrupt
    if eval_step != step:  # resumed at its last step from an interruption: the final figure is owed
        last_eval = validate()
    bar.close()
    logger.close()
    env.close()
    save_policy(agent.policy(), run_dir / "policy")
    segments = trained()
    result = {
        "env_id": loop.env_id,
        "delay": loop.delay,
        "steps": step,
        "seed": loop.seed,
        "final_validation_return": last_eval,
        "best_validation_return": best,
        **({"stop_at": loop.stop_at, "reached_stop_at": reached} if loop.stop_at is not None else {}),
        "wall_s": sum(s["wall_s"] for s in segments),  # the same clock reading as its last segment
        "segments": segments,
        "torch_threads": torch.get_num_threads(),
        "git_commit": commit,
        "hardware": hardware(),
        "software": software_versions(),
    }
    write_text_atomic(run_dir / "result.json", json.dumps(result, indent=2))
    return result


def start_imitation(
    config: Any, data: Any, observation: str, run_dir: Path, resume: bool
) -> tuple[LoopConfig, Any]:
    """The shared start of a run from demonstrations: its loop, its folder with config.json (the full
    `config`, its steps resolved), torch threads and seed, and the K demonstrations it learns from."""
    from idrl.data.loader import choose_episodes

    meta = data.meta
    loop = LoopConfig(
        env_id=meta.env_id, delay=meta.delay, observation=observation, pre_actions=meta.pre_actions.value,
        steps=config.steps, seed=config.seed, eval_every=config.eval_every, eval_episodes=config.eval_episodes,
        checkpoint_every=config.checkpoint_every,
    )  # fmt: skip
    episodes = choose_episodes(data.num_episodes, config.n_traj, seed=config.seed)  # before the folder
    prepare_run_dir(run_dir, config, resume, dataset_path=str(data.path))
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    return loop, episodes


def run_imitation(
    agent: Agent,
    algo: str,
    data: Any,
    loop: LoopConfig,
    run_dir: Path,
    resume: bool,
    progress: bool,
    n_traj: int,
) -> dict[str, Any]:
    """`run_loop` for the learners from demonstrations (IDRL, DAC, AIRL): logs the normalised score
    (R - R_random) / (R_expert - R_random), R_expert the dataset's mean return and R_random a uniform
    policy's on the validation seeds, and writes result.json with the dataset, both references and
    the final normalised score. The dataset's content checksum goes in too: a dataset regenerated on
    another CPU can differ in its low bits (docs/datasets.md), so its id alone does not say which
    demonstrations a run learnt from."""
    from idrl.data.manifest import content_checksum
    from idrl.delay import parse_pre_actions
    from idrl.envs import task_spaces
    from idrl.policy import RandomPolicy

    meta = data.meta
    random_policy = RandomPolicy(task_spaces(meta.env_id)[1])
    pre = parse_pre_actions(loop.pre_actions)
    random_return = evaluate(
        random_policy, meta.env_id, loop.delay, loop.eval_episodes, VALIDATION_SEED, pre
    ).mean
    expert_return = meta.return_mean

    def normalised(step: int, value: float) -> dict[str, float]:
        return {"eval/normalised_score": (value - random_return) / (expert_return - random_return)}

    result = run_loop(agent, loop, run_dir, resume, progress, desc=f"{algo} {meta.env_id} D={loop.delay}",
                      on_eval=normalised)  # fmt: skip
    result.update(algo=algo, dataset=data.name, dataset_checksum=content_checksum(data), n_traj=n_traj,
                  expert_return=expert_return, random_return=random_return)  # fmt: skip
    result["final_normalised_score"] = normalised(0, result["final_validation_return"])[
        "eval/normalised_score"
    ]
    write_text_atomic(run_dir / "result.json", json.dumps(result, indent=2))
    return result
