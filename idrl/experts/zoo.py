"""The expert zoo: shipped delayed experts (package data), looked up by task and delay.

Each expert is a folder ``zoo/<task>-d<D>/`` holding the policy (``policy.json``,
``model.safetensors``) and ``card.json``: task, delay, training steps and wall time, hardware, the
commands, the commit, and the return over 20+ deterministic episodes in the delayed environment on
the report seeds (never used for any selection), beside the teacher's return.

The delay-free SAC teachers are shipped too, in ``teachers/<task>-s<seed>/`` (same files): a
locomotion teacher costs hours of CPU, run folders live on one machine's disk, and every later
delay's expert is distilled from the task's teacher, so `idrl expert train` restores a shipped
teacher instead of training it again.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from idrl.errors import IdrlError
from idrl.experts.teacher import TeacherConfig, noise_tag
from idrl.fileutil import activity, atomic_dir
from idrl.policy import SPEC_FILE, WEIGHTS_FILE, ActorPolicy, load_policy
from idrl.provenance import git_commit, hardware, software_versions
from idrl.train.evaluate import evaluate
from idrl.train.logger import last_step, latest

ZOO = Path(__file__).parent / "zoo"
TEACHERS = Path(__file__).parent / "teachers"
FILED = Path("results/experts")  # finished runs' config, result and curve, kept in the repository
FILED_FILES = ("config.json", "result.json", "metrics.jsonl")
CARD_FILE = "card.json"
REPORT_SEED = 2  # the evaluator's seed set for reported figures (validation uses 1)
REPORT_EPISODES = 20


@dataclass(frozen=True)
class ZooEntry:
    env_id: str
    delay: int
    path: Path
    card: dict[str, Any]

    @property
    def is_teacher(self) -> bool:
        return "delay" not in self.card

    @staticmethod
    def of(card: dict[str, Any], path: Path) -> ZooEntry:
        """The entry of a card (a teacher's has no delay: 0)."""
        return ZooEntry(card["env_id"], int(card.get("delay", 0)), path, card)


def zoo_key(env_id: str, delay: int) -> str:
    return f"{env_id.lower()}-d{delay}"


def _shelf(folder: Path) -> list[ZooEntry]:
    """The entries of a folder of shipped policies, one subfolder with a card each (teachers: delay 0)."""
    entries = []
    for card_file in sorted(folder.glob(f"*/{CARD_FILE}")):
        card = json.loads(card_file.read_text())
        entries.append(ZooEntry.of(card, card_file.parent))
    return entries


def list_experts(zoo: Path | None = None) -> list[ZooEntry]:
    """Every shipped expert, sorted by task and delay."""
    return sorted(_shelf(zoo or ZOO), key=lambda e: (e.env_id, e.delay))


def find_expert(env_id: str, delay: int, zoo: Path | None = None) -> ZooEntry:
    """The shipped expert for (task, delay), or `IdrlError` naming the pairs that exist."""
    for entry in list_experts(zoo):
        if entry.env_id == env_id and entry.delay == delay:
            return entry
    pairs = ", ".join(f"{e.env_id} D={e.delay}" for e in list_experts(zoo)) or "none yet"
    raise IdrlError(
        f"no shipped expert for {env_id} with delay {delay}; shipped: {pairs}. "
        "Train one with `idrl expert train`, or pass --policy random|PATH"
    )


def evaluate_policy(
    policy: ActorPolicy, episodes: int | None = None, seed: int = REPORT_SEED
) -> dict[str, Any]:
    """Deterministic return in the policy's own delayed task, on the report seeds (`REPORT_EPISODES`
    episodes unless told)."""
    episodes = REPORT_EPISODES if episodes is None else episodes
    if episodes < 1:
        raise IdrlError(f"--episodes must be at least 1, got {episodes}")
    spec = policy.spec
    from idrl.delay import parse_pre_actions

    result = evaluate(policy, spec.env_id, spec.delay, episodes, seed, parse_pre_actions(spec.pre_actions))
    return {"return_mean": result.mean, "return_std": result.std, "episodes": episodes, "seed_set": seed}


def _check_finished(*folders: Path) -> None:
    for folder in folders:
        if not (folder / "result.json").exists() or not (folder / "config.json").exists():
            raise IdrlError(f"{folder} holds no finished run (no result.json): finish it with --resume first")


def _place(policy_dir: Path, card: dict[str, Any], target: Path) -> ZooEntry:
    """Put a policy folder's files and its card at `target` (an expert's or a teacher's), replacing
    what was there only once all are written."""
    with atomic_dir(target, replace=True) as tmp:
        for name in (SPEC_FILE, WEIGHTS_FILE):
            shutil.copy2(policy_dir / name, tmp / name)
        (tmp / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    return ZooEntry.of(card, target)


def teacher_key(env_id: str, seed: int, state_noise: float = 0.0) -> str:
    return f"{env_id.lower()}{noise_tag(state_noise)}-s{seed}"


def shelved_teacher(env_id: str, seed: int, teachers: Path | None = None, state_noise: float = 0.0) -> Path:
    """The folder of the shipped teacher for (task, seed, state noise), whether or not it is there yet."""
    return (teachers or TEACHERS) / teacher_key(env_id, seed, state_noise)


def teacher_shelf(config: dict[str, Any], teachers: Path | None = None) -> Path:
    """`shelved_teacher` for a teacher run's saved config (its task, seed and state noise)."""
    return shelved_teacher(config["env_id"], config.get("seed", 0), teachers, config.get("state_noise", 0.0))


def list_teachers(teachers: Path | None = None) -> list[ZooEntry]:
    """Every shipped teacher (delay 0), sorted by task, seed and state noise."""
    return sorted(
        _shelf(teachers or TEACHERS),
        key=lambda e: (e.env_id, e.card["seed"], e.card["config"].get("state_noise", 0.0)),
    )


def ship_teacher(teacher_dir: Path, teachers: Path | None = None) -> ZooEntry:
    """Evaluate a finished teacher run's best policy on the report seeds and copy it, with a card
    holding its config and result, onto the teacher shelf."""
    teacher_dir = Path(teacher_dir)
    _check_finished(teacher_dir)
    policy = load_policy(teacher_dir / "best")
    if policy.spec.delay != 0:
        raise IdrlError(
            f"{teacher_dir} is not a delay-free teacher run (its policy has delay {policy.spec.delay})"
        )
    config = json.loads((teacher_dir / "config.json").read_text())
    result = json.loads((teacher_dir / "result.json").read_text())
    noise = config.get("state_noise", 0.0)
    seen = f"its actor on states with noise of {noise:g} state stds" if noise else "on the true state"
    card = {
        "env_id": policy.spec.env_id,
        "seed": config["seed"],
        "algorithm": f"sac (delay-free, {seen})",
        "evaluation": evaluate_policy(policy),
        "policy_sha256": policy.checkpoint_hash,
        "selected": "best/ (best mean return on the validation seeds)",
        "config": config,
        "result": result,
        "commands": [
            f"idrl expert teacher --env {policy.spec.env_id} --steps {result['steps']} --seed {config['seed']}"
            + (f" --state-noise {config['state_noise']:g}" if config.get("state_noise") else ""),
            f"idrl expert ship-teacher {teacher_dir}",
        ],
        "git_commit": git_commit(),
        "hardware": hardware(),
        "software": software_versions(),  # the evaluation's: MuJoCo releases move returns a little
    }
    target = teacher_shelf(config, teachers)
    return _place(teacher_dir / "best", card, target)


def restore_teacher(
    env_id: str, seed: int, run_dir: Path, teachers: Path | None = None, state_noise: float = 0.0
) -> bool:
    """Make `run_dir` the finished teacher run of the shipped teacher for (task, seed, state noise), if
    one is shipped and `run_dir` holds no run yet (an unfinished local run is left to resume); True if restored."""
    shipped = shelved_teacher(env_id, seed, teachers, state_noise)
    run_dir = Path(run_dir)
    if not (shipped / CARD_FILE).exists() or run_dir.exists():
        return False
    card = json.loads((shipped / CARD_FILE).read_text())
    with atomic_dir(run_dir) as tmp:
        (tmp / "best").mkdir()
        for name in (SPEC_FILE, WEIGHTS_FILE):
            shutil.copy2(shipped / name, tmp / "best" / name)
        (tmp / "config.json").write_text(json.dumps(card["config"], indent=2) + "\n")
        (tmp / "result.json").write_text(json.dumps(card["result"], indent=2) + "\n")
    return True


def train_command(config: dict[str, Any]) -> str:
    """The `idrl expert train` line that repeats a VDPO run from its saved config (what it departs
    from the defaults in, beside task, delay, steps and seed), with `--teacher-steps` when its
    teacher's run (beside it, if there) had a budget other than the task's, `--teacher-noise` when
    it had a state noise."""
    from idrl.experts.vdpo import VDPOConfig  # here: vdpo imports this module

    parts = [f"idrl expert train --env {config['env_id']} --delay {config['delay']}",
             f"--steps {config['steps']} --seed {config['seed']}"]  # fmt: skip
    for key in ("belief", "belief_hidden", "belief_horizon", "eval_every", "stop_at"):
        default = getattr(VDPOConfig, key)
        value = config.get(key, default)
        if (tuple(value) if isinstance(value, list) else value) != default:
            shown = ",".join(map(str, value)) if isinstance(value, list | tuple) else value
            parts.append(f"--{key.replace('_', '-')} {shown}")
    teacher_config = Path(config["teacher"]).parent / "config.json" if config.get("teacher") else None
    if teacher_config and teacher_config.exists():
        teacher = json.loads(teacher_config.read_text())
        steps = teacher.get("steps")
        if steps is not None and steps != TeacherConfig(env_id=config["env_id"]).total_steps:
            parts.append(f"--teacher-steps {steps}")
        if teacher.get("state_noise"):
            parts.append(f"--teacher-noise {teacher['state_noise']:g}")
    return " ".join(parts)


def ship(run_dir: Path, teacher_dir: Path, zoo: Path | None = None, which: str = "best") -> ZooEntry:
    """Evaluate a finished VDPO run's policy on the report seeds and copy it, with its card, into the zoo."""
    run_dir, teacher_dir = Path(run_dir), Path(teacher_dir)
    _check_finished(run_dir, teacher_dir)
    policy = load_policy(run_dir / which)
    teacher = load_policy(teacher_dir / "best")
    run_config = json.loads((run_dir / "config.json").read_text())
    run_result = json.loads((run_dir / "result.json").read_text())
    teacher_config = json.loads((teacher_dir / "config.json").read_text())
    teacher_result = json.loads((teacher_dir / "result.json").read_text())
    spec = policy.spec
    card = {
        "env_id": spec.env_id,
        "delay": spec.delay,
        "pre_actions": spec.pre_actions,
        "algorithm": f"vdpo ({run_config.get('belief', 'head')} belief, distilled from a SAC teacher"
        f"{_noise(teacher_config)}; see idrl/experts/vdpo.py)",
        "evaluation": evaluate_policy(policy),
        "teacher_evaluation": evaluate_policy(teacher),
        "policy_sha256": policy.checkpoint_hash,
        "selected": f"{which}/ (best mean return on the validation seeds)"
        if which == "best"
        else f"{which}/",
        "vdpo": {"config": run_config, "result": run_result},
        "teacher": {"config": teacher_config, "result": teacher_result},
        "commands": [
            train_command(run_config),
            f"idrl expert ship {run_dir} --teacher {teacher_dir}",
        ],
        "git_commit": git_commit(),
        "hardware": hardware(),
        "software": software_versions(),  # the evaluation's: MuJoCo releases move returns a little
    }
    target = (zoo or ZOO) / zoo_key(spec.env_id, spec.delay)
    return _place(run_dir / which, card, target)


@dataclass(frozen=True)
class Shipping:
    """What `--ship` did with one finished run: the entry shipped (None: `why_not` says why), and
    where the run was filed."""

    run_dir: Path
    entry: ZooEntry | None
    why_not: str
    filed: Path


def _ship_one(
    run_dir: Path, config: dict[str, Any], teacher_dir: Path | None, zoo: Path | None, teachers: Path | None
) -> tuple[ZooEntry | None, str]:
    result = json.loads((run_dir / "result.json").read_text())
    if result.get("stop_at") is not None and not result.get("reached_stop_at"):
        return (
            None,
            f"its best validation return {result['best_validation_return']:.2f} missed --stop-at {result['stop_at']:.2f}",
        )
    if teacher_dir is None:
        target = teacher_shelf(config, teachers)
    else:
        target = (zoo or ZOO) / zoo_key(config["env_id"], config["delay"])
    if (target / CARD_FILE).exists():
        card = json.loads((target / CARD_FILE).read_text())
        shipped = (card["result"] if teacher_dir is None else card["vdpo"]["result"])[
            "best_validation_return"
        ]
        if shipped >= result["best_validation_return"]:
            return None, (
                f"{target} is shipped with a validation return as high "
                f"({shipped:.2f}; this run's best {result['best_validation_return']:.2f})"
            )
    entry = ship_teacher(run_dir, teachers) if teacher_dir is None else ship(run_dir, teacher_dir, zoo)
    return entry, ""


def ship_finished(
    run_dir: Path, filed: Path = FILED, zoo: Path | None = None, teachers: Path | None = None
) -> list[Shipping]:
    """`--ship`: ship a run that has just finished and file it. A teacher run goes onto the teacher
    shelf; a VDPO run into the zoo, after its teacher (read from its config) where none is shipped
    for that task and seed. A run is not shipped if it missed its `--stop-at`, or if the policy
    shipped for its key was selected at a validation return as high: the choice reads validation
    returns only, the report seeds stay out of every selection."""
    run_dir = Path(run_dir)
    _check_finished(run_dir)
    config = json.loads((run_dir / "config.json").read_text())
    done = []
    teacher_dir = Path(config["teacher"]).parent if "teacher" in config else None
    if teacher_dir is not None:
        teacher = json.loads((teacher_dir / "config.json").read_text())
        if not (teacher_shelf(teacher, teachers) / CARD_FILE).exists():
            done += ship_finished(teacher_dir, filed, zoo, teachers)
    entry, why_not = _ship_one(run_dir, config, teacher_dir, zoo, teachers)
    return [*done, Shipping(run_dir, entry, why_not, file_run(run_dir, filed))]


def file_run(run_dir: Path, filed: Path = FILED) -> Path:
    """Copy a finished teacher or VDPO run's config, result and curve to `filed`/<task>/<run>/, so
    that its figures outlive the machine it trained on (run folders, checkpoints included, do not)."""
    run_dir = Path(run_dir)
    _check_finished(run_dir)
    target = Path(filed) / run_dir.resolve().parent.name / run_dir.resolve().name  # "run" has a parent too
    with atomic_dir(target, replace=True) as tmp:
        for name in FILED_FILES:
            if (run_dir / name).exists():
                shutil.copy2(run_dir / name, tmp / name)
    return target


def unshipped_runs(filed: Path, zoo: Path | None = None) -> list[dict[str, Any]]:
    """The result.json of every filed VDPO run (``<task>/vdpo-*/`` under `filed`) whose (task,
    delay) has no shipped expert: the attempts that did not reach the zoo, with their belief."""
    shipped = {(e.env_id, e.delay) for e in list_experts(zoo)}
    results = []
    for path in sorted(Path(filed).glob("*/vdpo-*/result.json")):
        config = json.loads((path.parent / "config.json").read_text())
        result = {
            **json.loads(path.read_text()),
            "folder": str(path.parent),
            "belief": config.get("belief", "head"),
        }
        if (result["env_id"], int(result["delay"])) not in shipped:
            results.append(result)
    return results


def runs_under_way(runs: Path) -> list[dict[str, Any]]:
    """Teacher and VDPO runs under `runs` that started and have not finished (no result.json): how
    far each got, its latest validation return, whether a process trains it, and how to resume it
    (with `--ship`, so that it is shipped or filed once it is done)."""
    found = []
    for path in sorted([*runs.glob("*/teacher-*s*/config.json"), *runs.glob("*/vdpo-*-s*/config.json")]):
        folder, config = path.parent, json.loads(path.read_text())
        if (folder / "result.json").exists():
            continue
        env_id, vdpo = config["env_id"], "delay" in config
        budget = config["steps"] or TeacherConfig(env_id=env_id).total_steps
        noise = f" --state-noise {config['state_noise']:g}" if config.get("state_noise") else ""
        resume = (
            f"{train_command({**config, 'steps': budget})} --root {runs} --resume --ship"
            if vdpo
            else f"idrl expert teacher --env {env_id} --seed {config['seed']} --eval-every {config['eval_every']} "
            f"--steps {budget}{noise} --out {folder} --resume --ship"
        )
        found.append({
            "env_id": env_id, "run": folder.name if vdpo else "teacher", "step": last_step(folder) or 0,
            "budget": budget, "validation": latest(folder, "eval/return"), "state": activity(folder), "resume": resume,
        })  # fmt: skip
    return found


def _noise(teacher_config: dict[str, Any]) -> str:
    noise = teacher_config.get("state_noise", 0.0)
    return f" (state noise {noise:g})" if noise else ""


def report(
    zoo: Path | None = None,
    runs: Path = Path("runs/experts"),
    teachers: Path | None = None,
    filed: Path = FILED,
) -> str:
    """docs/experts.md: every shipped expert beside the paper's, rendered from the cards alone, the
    shipped teachers, the filed VDPO runs (under `filed`) that were not shipped, from their result
    files, and the runs under `runs` (this machine's) still under way."""
    from idrl.experts.paper import EXPERT_RETURNS

    lines = [
        "# Shipped delayed experts",
        "",
        "Rendered by `idrl expert report` from the cards in `idrl/experts/zoo/*/card.json`; every figure",
        "below is read from a card, which `idrl expert ship` wrote after evaluating the expert on the report",
        f"seeds ({REPORT_EPISODES} deterministic episodes in the delayed environment; validation used other seeds).",
        "The paper's column is cited from its Table 1 (`idrl/experts/paper.py`); '-' where the paper has none.",
        "The paper does not say how it measured its experts; the public VDPO code (`rollout_trans_decision`",
        "in QingyuanWuNothing/VDPO's VDPO.py) resets every evaluation episode with the run's one seed, so its",
        "10 episodes start from one initial state (after one random first action). Ours start from 20.",
        "",
        "| task | delay | ours: return (mean +- std) | paper VDPO expert | teacher (delay-free) | belief | VDPO steps | best validation / --stop-at | wall time (s) | commit |",
        "|---|---:|---:|---:|---:|---|---:|---:|---:|---|",
    ]
    for e in list_experts(zoo):
        ev, te = e.card["evaluation"], e.card["teacher_evaluation"]
        paper = EXPERT_RETURNS.get((e.env_id, e.delay))
        vdpo = e.card["vdpo"]["result"]
        target = vdpo.get("stop_at")
        validation = f"{vdpo['best_validation_return']:.2f} / {'-' if target is None else f'{target:.2f}'}"
        lines.append(
            f"| {e.env_id} | {e.delay} | {ev['return_mean']:.2f} +- {ev['return_std']:.2f} | "
            f"{'-' if paper is None else f'{paper:.2f}'} | {te['return_mean']:.2f} +- {te['return_std']:.2f}{_noise(e.card['teacher']['config'])} | "
            f"{e.card['vdpo']['config'].get('belief', 'head')} | {vdpo['steps']} | {validation} | {vdpo['wall_s']:.0f} | `{(e.card['git_commit'] or '-')[:10]}` |"
        )
    lines += [
        "",
        "Hardware, commands and full configs are in each card. How the experts are built and where they",
        "depart from the reference VDPO code: see the docstring of `idrl/experts/vdpo.py`. A run trained",
        "with `--stop-at` ended at the first evaluation whose validation return reached its target (its",
        "card's `vdpo.config.stop_at`): the return above, on other seeds, can fall short of it. One whose",
        "best validation return stays under its `--stop-at` ran its whole budget without reaching it and",
        "was shipped by hand (`idrl expert ship`) as the best expert there is for that delay.",
        "What holds the long delays back: results/bench-belief-return.md sets each expert beside the",
        "teacher acting on that expert's predicted s_t (the belief's ceiling), and",
        "results/bench-belief-direct.md compares belief models and results/bench-student-capacity.md",
        "students of other widths on the same rows. On a chaotic task one fall moves a 20-episode figure",
        "a lot, and rounding alone can decide it: results/bench-batch-rounding.md evaluates the Walker2d-v4",
        "teacher over the same episodes one environment at a time and 20 together.",
        "results/bench-teacher-noise.md puts teachers on states with Gaussian noise of a belief's error size,",
        "and results/bench-belief-return-noisy-teacher.md a teacher trained on such noise (`--state-noise`)",
        "on that belief: the test of distilling from a teacher that asks less of the belief.",
        "results/bench-teacher-noise-d25.md does the same for the HalfCheetah-v4 D=25 belief, whose error is",
        "larger, and results/bench-belief-return-tnoise.md sets the shipped HalfCheetah-v4 D=10 and D=25",
        "experts beside their state-noise teacher acting on their own beliefs; results/bench-belief-transformer.md",
        "trains the reference's transformer belief (`--belief transformer`) beside the MLP ones on the same rows.",
        "",
    ]
    shelf = list_teachers(teachers)
    if shelf:
        lines += [
            "## Shipped teachers",
            "",
            "The delay-free SAC teachers in `idrl/experts/teachers/*/` (`idrl expert ship-teacher`), from",
            "which every delay's expert is distilled; `idrl expert train` restores the task's teacher from",
            f"here instead of training it. Return: {REPORT_EPISODES} deterministic episodes on the report seeds.",
            "A seed marked with a state noise is another teacher, trained with `--state-noise` (its actor acts",
            "and learns on noisy states, see `idrl/experts/vdpo.py`), used by `idrl expert train --teacher-noise`.",
            "",
            "| task | seed | return (mean +- std) | best validation return | steps | wall time (s) | commit |",
            "|---|---:|---:|---:|---:|---:|---|",
        ]
        for e in shelf:
            ev, result = e.card["evaluation"], e.card["result"]
            wall = result.get("wall_s")
            lines.append(
                f"| {e.env_id} | {e.card['seed']}{_noise(e.card['config'])} | "
                f"{ev['return_mean']:.2f} +- {ev['return_std']:.2f} | "
                f"{result['best_validation_return']:.2f} | {result['steps']} | "
                f"{'-' if wall is None else f'{wall:.0f}'} | `{(result.get('git_commit') or '-')[:10]}` |"
            )
        lines.append("")
    unshipped = unshipped_runs(filed, zoo)
    if unshipped:
        lines += [
            "## Trained, not shipped",
            "",
            f"Finished VDPO runs filed under `{filed}` (`idrl expert file RUN`) for a (task, delay) without a",
            "shipped expert, read from their `result.json` (returns on the validation seeds; each run's",
            "`config.json` holds its settings, `metrics.jsonl` its curve).",
            "",
            "| task | delay | belief | steps | seed | best validation return | final validation return | paper VDPO expert | run |",
            "|---|---:|---|---:|---:|---:|---:|---:|---|",
        ]
        for r in unshipped:
            paper = EXPERT_RETURNS.get((r["env_id"], int(r["delay"])))
            lines.append(
                f"| {r['env_id']} | {r['delay']} | {r['belief']} | {r['steps']} | {r['seed']} | {r['best_validation_return']:.2f} | "
                f"{r['final_validation_return']:.2f} | {'-' if paper is None else f'{paper:.2f}'} | `{r['folder']}` |"
            )
        lines.append("")
    under_way = runs_under_way(runs)
    if under_way:
        lines += [
            "## Under way",
            "",
            f"Runs under `{runs}` started and not finished, read from their folders (validation seeds), with",
            "the command that resumes each from its last checkpoint and, once it is done, ships it (unless",
            "the shipped one has a validation return as high, or it missed its `--stop-at`) and files it.",
            "",
            "| task | run | steps done | budget | latest validation return | state | resume with |",
            "|---|---|---:|---:|---:|---|---|",
        ]
        for r in under_way:
            value = "-" if r["validation"] is None else f"{r['validation']:.2f}"
            lines.append(
                f"| {r['env_id']} | {r['run']} | {r['step']} | {r['budget']} | {value} | {r['state']} | `{r['resume']}` |"
            )
        lines.append("")
    return "\n".join(lines)
