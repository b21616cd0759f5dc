"""Hub cards (README.md with YAML front matter), rendered from the records idrl pushes, never by hand."""

from __future__ import annotations

from typing import Any

import yaml

DATASET_TAGS = ("idrl", "minari", "delayed-rl", "imitation-learning", "reinforcement-learning")


def dataset_summary(dataset_id: str, meta: Any) -> dict[str, Any]:
    """The card row of one dataset, from its `DatasetMeta` (kept in idrl-hub.json beside the files)."""
    card = meta.policy_card or {}
    evaluation = card.get("evaluation") or {}
    return {
        "dataset_id": dataset_id,
        "env_id": meta.env_id,
        "delay": meta.delay,
        "pre_actions": meta.pre_actions.value,
        "episodes": meta.num_episodes,
        "steps": meta.num_steps,
        "return_mean": meta.return_mean,
        "return_std": meta.return_std,
        "policy": meta.policy.name,
        "policy_sha256": meta.policy.checkpoint_hash,
        "expert_card_return": evaluation.get("return_mean"),
        "expert_card_return_std": evaluation.get("return_std"),
        "expert_card_episodes": evaluation.get("episodes"),
        "seed": meta.seed,
        "command": meta.command,
        "git_commit": meta.git_commit,
    }


def _front_matter(fields: dict[str, Any]) -> str:
    return "---\n" + yaml.safe_dump(fields, sort_keys=False) + "---\n"


def dataset_card(repo_id: str, rows: list[dict[str, Any]], license_id: str) -> str:
    """The dataset repository's card: every idrl dataset it holds, and how to load each."""
    org, name = repo_id.split("/")
    envs = sorted({r["env_id"] for r in rows})
    delays = sorted({r["delay"] for r in rows})
    fields = {
        "license": license_id,
        "pretty_name": f"{name}: delayed-observation demonstrations (idrl)",
        "task_categories": ["reinforcement-learning", "robotics"],
        "tags": [*DATASET_TAGS, *envs, *(f"delay-{d}" for d in delays)],
    }
    lines = [
        _front_matter(fields),
        f"# {repo_id}",
        "",
        "Demonstrations recorded under a constant observation delay D by idrl, the "
        "toolkit for imitation learning from delayed demonstrations: at step t the acting policy saw "
        "s_(t-D) (the first state repeated at the start), not s_t. Each dataset is a plain "
        "[Minari](https://minari.farama.org) HDF5 dataset; idrl adds the true states (`infos/state`), "
        "the pre-episode actions of every episode and its metadata under the key `idrl`.",
        "",
        "| dataset | environment | delay D | episodes | steps | return (mean ± std) | acting policy | expert card return |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in sorted(rows, key=lambda r: r["dataset_id"]):
        card = "-" if r["expert_card_return"] is None else (
            f"{r['expert_card_return']:.2f} ± {r['expert_card_return_std']:.2f} ({r['expert_card_episodes']} episodes)"
        )  # fmt: skip
        policy = r["policy"] + (f" (sha256 {r['policy_sha256'][:12]}…)" if r["policy_sha256"] else "")
        lines.append(
            f"| `{r['dataset_id']}` | {r['env_id']} | {r['delay']} | {r['episodes']} | {r['steps']} | "
            f"{r['return_mean']:.2f} ± {r['return_std']:.2f} | {policy} | {card} |"
        )
    first = sorted(rows, key=lambda r: r["dataset_id"])[0]["dataset_id"]
    rest = first.split("/", 1)[1]
    lines += [
        "",
        "The return columns come from the datasets' own metadata; the expert card return is the acting "
        "expert's deterministic return on idrl's report seeds, recorded when it was shipped.",
        "",
        "## Load it",
        "",
        "With idrl:",
        "",
        "```bash",
        f"idrl hub pull {repo_id}/{rest}",
        f"idrl train --dataset hf://{repo_id}/{rest}",
        "```",
        "",
        "With plain Minari (its Hugging Face remote reads this layout):",
        "",
        "```bash",
        f"MINARI_REMOTE=hf://{org} minari download {first}",
        "```",
        "",
        "```python",
        "import minari",
        f'dataset = minari.load_dataset("{first}")',
        "```",
        "",
        "## Files",
        "",
        "Each dataset lives in `<name-vN>/data/` (`main_data.hdf5`, `metadata.json`), beside `idrl-hub.json` "
        "(sha256 of each file and a content checksum over every array, verified by `idrl hub pull`). "
        "`namespace_metadata.json` lists the datasets for Minari.",
        "",
        "## Provenance",
        "",
    ]
    for r in sorted(rows, key=lambda r: r["dataset_id"]):
        lines.append(
            f"- `{r['dataset_id']}`: episode i reset with seed {r['seed']} + i; pre-episode actions "
            f"`{r['pre_actions']}`; written by `{r['command'] or '-'}` at commit `{r['git_commit'] or '-'}`."
        )
    return "\n".join(lines) + "\n"


def expert_card(repo_id: str, card: dict[str, Any], license_id: str) -> str:
    """The model repository's card for a shipped delayed expert, with its evaluation."""
    env_id, delay = card["env_id"], card["delay"]
    ev = card["evaluation"]
    fields = {
        "license": license_id,
        "library_name": "idrl",
        "tags": ["idrl", "delayed-rl", "reinforcement-learning", "safetensors", env_id, f"delay-{delay}"],
        "model-index": [
            {
                "name": repo_id.split("/")[1],
                "results": [
                    {
                        "task": {"type": "reinforcement-learning", "name": "reinforcement-learning"},
                        "dataset": {"type": env_id, "name": f"{env_id} with observation delay {delay}"},
                        "metrics": [
                            {
                                "type": "mean_reward",
                                "value": f"{ev['return_mean']:.2f} +/- {ev['return_std']:.2f}",
                                "name": "mean_reward",
                            }
                        ],
                    }
                ],
            }
        ],
    }
    teacher = card.get("teacher_evaluation") or {}
    lines = [
        _front_matter(fields),
        f"# {repo_id}: a delayed expert for {env_id}, D = {delay}",
        "",
        f"A policy that acts on observations delayed by {delay} steps: its input is the augmented state "
        f"(s_(t-D), a_(t-D), ..., a_(t-1)); pre-episode actions `{card.get('pre_actions', 'zeros')}`. "
        f"Algorithm: {card.get('algorithm', '-')}.",
        "",
        "| evaluation | return (mean ± std) | episodes | seed set |",
        "|---|---:|---:|---:|",
        f"| delayed expert | {ev['return_mean']:.2f} ± {ev['return_std']:.2f} | {ev['episodes']} | {ev['seed_set']} |",
    ]
    if teacher:
        lines.append(
            f"| its delay-free teacher | {teacher['return_mean']:.2f} ± {teacher['return_std']:.2f} | "
            f"{teacher['episodes']} | {teacher['seed_set']} |"
        )
    lines += [
        "",
        "Deterministic actions in the delayed environment, on idrl's report seeds (never used for selection).",
        "",
        "## Use it",
        "",
        "```bash",
        f"idrl hub pull-expert {repo_id}",
        f"idrl collect --env {env_id} --delay {delay} --policy ~/.idrl/experts/{repo_id} --n 100",
        "```",
        "",
        "```python",
        "import idrl",
        f'policy = idrl.load_policy("~/.idrl/experts/{repo_id}")  # safetensors + JSON, no pickle',
        "```",
        "",
        "Files: `policy.json` (task, delay, convention, architecture), `model.safetensors`, `card.json` "
        "(the full training record: configs, commands, commit, hardware), `idrl-hub.json` (checksums).",
    ]
    return "\n".join(lines) + "\n"
