"""Result files and the results table.

`archive(run_dir, results_dir)` evaluates a finished run's final policy on the report seeds (never
used for any choice during training) and copies what is needed to repeat and judge the run
(config.json, result.json, metrics.jsonl (gzipped when large), the policy) into ``results/runs/...``, with the evaluation
in ``eval.json``. `snapshot(run_dir, results_dir)` files the curve so far of a run still under way
(a 1M-step run spans sessions) into ``results/progress/...``, shown apart and on the validation seeds
only, until `archive` files the finished run and drops it. `read_results(results_dir)` reads those
files once; `curves`, `progress_curves`, `render` and `render_latex` draw the figures, docs/results.md
and the LaTeX tables from what it read alone.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import shutil
from collections import Counter, defaultdict
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from idrl.errors import IdrlError
from idrl.experiments import tables
from idrl.experts.paper import paper_row
from idrl.experts.zoo import REPORT_EPISODES, evaluate_policy, find_expert
from idrl.fileutil import atomic_dir, write_text_atomic
from idrl.policy import load_policy
from idrl.provenance import git_commit, hardware

FILES = ("config.json", "result.json")
METRICS = "metrics.jsonl"
GZIP_ABOVE = 1_000_000  # bytes: a larger metrics.jsonl is filed gzipped (AIRL logs ~100k short episodes)
PROGRESS = "progress"  # results/progress/<algo>/<dataset>/<cell>: snapshots of runs under way


def _label(algo: str, config: dict) -> str:
    """A run's row: its algorithm, with bfloat16 autocast runs apart (their learning-parity check)."""
    return algo + "+bf16" if config.get("bf16") else algo


def _copy_metrics(run_dir: Path, dst: Path) -> None:
    """metrics.jsonl into dst, gzipped when large; complete lines only (a live run may be writing)."""
    text = (run_dir / METRICS).read_text()
    text = text[: text.rfind("\n") + 1]
    if len(text) > GZIP_ABOVE:
        (dst / f"{METRICS}.gz").write_bytes(gzip.compress(text.encode(), mtime=0))
    else:
        (dst / METRICS).write_text(text)


def archive(run_dir: Path, results_dir: Path) -> Path:
    """Evaluate a finished run on the report seeds and file it under results_dir; return the folder."""
    run_dir = Path(run_dir)
    if not (run_dir / "result.json").exists():
        raise IdrlError(f"{run_dir} holds no finished run (no result.json): finish it with --resume first")
    result = json.loads((run_dir / "result.json").read_text())
    policy = load_policy(run_dir / "policy")
    algo = _label(result.get("algo", policy.spec.name), json.loads((run_dir / "config.json").read_text()))
    target = Path(results_dir) / "runs" / algo / run_dir.parent.name / run_dir.name
    evaluation = {**evaluate_policy(policy), "git_commit": git_commit(), "hardware": hardware()}
    best = (
        run_dir / "best"
    )  # selected on the validation seeds during training, judged here on the report seeds
    if best.is_dir():
        evaluation["best"] = evaluate_policy(load_policy(best))
    with atomic_dir(target, replace=True) as tmp:
        for name in FILES:
            shutil.copy2(run_dir / name, tmp / name)
        _copy_metrics(run_dir, tmp)
        for folder in ("policy", "best"):
            if (run_dir / folder).is_dir():
                shutil.copytree(run_dir / folder, tmp / folder)
        (tmp / "eval.json").write_text(json.dumps(evaluation, indent=2) + "\n")
    progress = Path(results_dir) / PROGRESS
    snapshot_dir = progress / target.relative_to(Path(results_dir) / "runs")
    shutil.rmtree(snapshot_dir, ignore_errors=True)
    for parent in (snapshot_dir.parent, snapshot_dir.parent.parent):  # emptied: <dataset>, <algo>
        with contextlib.suppress(OSError):
            parent.rmdir()
    return target


def snapshot(run_dir: Path, results_dir: Path) -> Path:
    """File the config and curve so far of a run still under way; return the folder.

    ``progress.json`` says how far it got (its last logged step against its budget, the latest and
    best validation returns), the dataset's expert return, and the commit and hardware it ran on.
    Returns are on the validation seeds: a snapshot is never a result; `archive` makes one."""
    run_dir = Path(run_dir)
    if (run_dir / "result.json").exists():
        raise IdrlError(f"{run_dir} has finished: file it with `idrl results add {run_dir}` instead")
    if not (run_dir / "config.json").exists() or not (run_dir / METRICS).exists():
        raise IdrlError(f"{run_dir} is not a training run folder (no config.json and metrics.jsonl)")
    from idrl.data.loader import read_metadata, resolve_dataset

    config = json.loads((run_dir / "config.json").read_text())
    if "algo" in config:
        algo = config["algo"]
    elif "ppo" in config:
        algo = "airl"
    else:
        raise IdrlError(f"{run_dir} is an offline run (bc): it finishes in minutes; file it when done")
    _, meta = read_metadata(*resolve_dataset(config.get("dataset_path") or config["dataset"]))
    label = _label(algo, config)
    target = Path(results_dir) / PROGRESS / label / run_dir.parent.name / run_dir.name
    with atomic_dir(target, replace=True) as tmp:
        shutil.copy2(run_dir / "config.json", tmp / "config.json")
        _copy_metrics(run_dir, tmp)
        rows = _rows(tmp)
        steps, values = _curve(tmp, rows)
        if not len(steps):
            raise IdrlError(f"{run_dir} has no validation evaluation yet: snapshot it after its first one")
        status = {
            "algo": label,
            "env_id": meta.env_id,
            "delay": meta.delay,
            "n_traj": config.get("n_traj") or meta.num_episodes,
            "seed": config["seed"],
            "step": max(r["step"] for r in rows),
            "budget": config["steps"],
            "latest_validation": {"step": int(steps[-1]), "return": float(values[-1])},
            "best_validation": {"step": int(steps[values.argmax()]), "return": float(values.max())},
            "expert_return": meta.return_mean,
            "run_dir": run_dir.as_posix(),
            "git_commit": git_commit(),
            "hardware": hardware(),
            "taken_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        (tmp / "progress.json").write_text(json.dumps(status, indent=2) + "\n")
    return target


def reference_rows(env_id: str, delay: int, results_dir: Path, episodes: int = REPORT_EPISODES) -> Path:
    """Uniform-random and zero-action returns in the delayed task, and the delay-free teacher's (the
    oracle, from the shipped expert's card), on the report seeds, as a file."""
    from idrl.envs import make_env
    from idrl.experts.zoo import REPORT_SEED
    from idrl.policy import RandomPolicy, ZeroPolicy
    from idrl.train.evaluate import evaluate

    with make_env(env_id, delay) as env:
        policies = (RandomPolicy(env.action_space), ZeroPolicy(env.action_space))
    rows = {}
    for policy in policies:
        result = evaluate(policy, env_id, delay, episodes, REPORT_SEED)
        rows[policy.name] = {"return_mean": result.mean, "return_std": result.std, "episodes": episodes}
    try:  # the oracle: the shipped expert's delay-free teacher, as its card measured it (same seeds)
        teacher = find_expert(env_id, delay).card["teacher_evaluation"]
        rows["oracle"] = {k: teacher[k] for k in ("return_mean", "return_std", "episodes")}
    except IdrlError:
        pass  # no shipped expert for this task and delay: no oracle row
    path = Path(results_dir) / "reference" / f"{env_id.lower()}-d{delay}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "env_id": env_id,
        "delay": delay,
        "seed_set": REPORT_SEED,
        "rows": rows,
        "git_commit": git_commit(),
    }
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")
    return path


OFFLINE = ("bc", "bc-aug")  # trained on the data alone: their curves count updates, not environment steps
COLORS = {
    "idrl": "C0",
    "idrl-noaux": "C1",
    "dac": "C2",
    "airl": "C3",
    "bc": "C4",
    "bc-aug": "C5",
    "idrl+bf16": "C6",
}


@dataclass(frozen=True)
class Results:
    """A results folder as `read_results` found it, for the report's parts to draw from."""

    root: Path
    groups: dict[tuple, list[dict]]  # filed runs by (algorithm, task, delay, demonstrations)
    under_way: list[tuple[Path, dict]]  # (snapshot folder, progress.json) of runs not filed yet
    references: dict[tuple[str, int], dict]  # reference rows (random, zero action, oracle) by (task, delay)
    variants: list[tuple[Path, str]]  # (folder, title) of the variants filed apart


def read_results(results_dir: Path) -> Results:
    """Read the filed runs, the snapshots of runs under way, the reference rows and the variants, once."""
    root = Path(results_dir)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for eval_file in sorted(root.glob("runs/*/*/*/eval.json")):
        folder = eval_file.parent
        result = json.loads((folder / "result.json").read_text())
        evaluation = json.loads(eval_file.read_text())
        algo = folder.parent.parent.name
        key = (algo, result["env_id"], result["delay"], result.get("n_traj"))
        groups[key].append({"folder": folder, "result": result, "eval": evaluation})
    under_way = []
    for status in sorted(root.glob(f"{PROGRESS}/*/*/*/progress.json")):
        folder = status.parent
        if not (root / "runs" / folder.relative_to(root / PROGRESS) / "eval.json").exists():
            under_way.append((folder, json.loads(status.read_text())))
    rows = (json.loads(p.read_text()) for p in root.glob("reference/*.json"))
    references = {(r["env_id"], r["delay"]): r for r in sorted(rows, key=lambda r: (r["env_id"], r["delay"]))}
    variants = [
        (readme.parent, readme.read_text().splitlines()[0].lstrip("# ").strip())
        for readme in sorted(root.glob("variants/*/README.md"))
    ]
    return Results(root, dict(groups), under_way, references, variants)


def _metrics_text(folder: Path) -> str:
    packed = folder / f"{METRICS}.gz"
    return (
        gzip.decompress(packed.read_bytes()).decode() if packed.exists() else (folder / METRICS).read_text()
    )


def _rows(folder: Path) -> list[dict]:
    return [json.loads(line) for line in _metrics_text(folder).splitlines()]


def _curve(folder: Path, rows: list[dict] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(steps, validation return) of one run, from its metrics.jsonl (or metrics.jsonl.gz), or from
    its rows when the caller has read them already."""
    rows = _rows(folder) if rows is None else rows
    points = [(r["step"], r["eval/return"]) for r in rows if "eval/return" in r]
    return np.array([p[0] for p in points]), np.array([p[1] for p in points])


def _panel(ax: Any, results: Results, setting: tuple) -> list[str]:
    """One (task, delay, demonstrations) panel: each online algorithm's validation return during
    training, mean over seeds with a band from the lowest to the highest seed; offline ones (BC) and
    the reference rows as horizontal lines at their final report-seed returns. Returns the panel's
    "algo xN seeds" notes."""
    env_id, delay, _ = setting
    notes = []
    for (algo, *key), runs in sorted(results.groups.items()):
        if tuple(key) != setting:
            continue
        color = COLORS.get(algo, "C7")
        notes.append(f"{algo} x{len(runs)}")
        if algo in OFFLINE:
            final = np.mean([r["eval"]["return_mean"] for r in runs])
            ax.axhline(final, ls="--", lw=1, color=color, label=f"{algo} (offline, final)")
            continue
        series = [_curve(r["folder"]) for r in runs]
        steps = sorted(set.intersection(*(set(s.tolist()) for s, _ in series)))
        values = np.array(
            [[dict(zip(s.tolist(), v.tolist(), strict=True))[t] for t in steps] for s, v in series]
        )
        ax.plot(steps, values.mean(0), color=color, label=algo)
        ax.fill_between(steps, values.min(0), values.max(0), color=color, alpha=0.2)
    if (env_id, delay) in results.references:
        for name, row in results.references[env_id, delay]["rows"].items():
            ax.axhline(row["return_mean"], ls=":", lw=1, color="grey")
            ax.annotate(name, (0.99, row["return_mean"]), fontsize=6, color="grey", ha="right", va="bottom",
                        xycoords=("axes fraction", "data"))  # fmt: skip
    return notes


def _shared_steps_axis(axes: list[Any]) -> None:
    """One step axis for a grid's panels, from the curves in all of them (a panel of offline methods
    alone has none); logarithmic when some budget is over 5x another (AIRL's 10x budget)."""
    spans = [(line.get_xdata()[0], line.get_xdata()[-1]) for ax in axes for line in ax.get_lines()
             if len(line.get_xdata()) > 2]  # fmt: skip
    if not spans:  # offline methods only: no steps to show
        for ax in axes:
            ax.set_xticks([])
            ax.set_xlabel("(offline methods only: final returns)", fontsize=8)
        return
    ends = [end for _, end in spans]
    log = max(ends) > 5 * min(ends)
    for ax in axes:
        if log:
            ax.set_xscale("log")
        ax.set_xlim(min(start for start, _ in spans), max(ends))


def curves(results: Results, figures_dir: Path) -> list[Path]:
    """One PNG grid per task, as in the paper's appendix: a panel per delay (rows) and number of
    demonstrations (columns), drawn by `_panel`, with one legend for the whole grid; a panel's corner
    says how many seeds each algorithm has there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = results.groups
    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for env_id in sorted({key[1] for key in groups}):
        delays = sorted({k[2] for k in groups if k[1] == env_id})
        demos = sorted({k[3] for k in groups if k[1] == env_id}, key=lambda n: n or 0)
        fig, axes = plt.subplots(len(delays), len(demos), figsize=(4.6 * len(demos), 3.3 * len(delays)),
                                 squeeze=False)  # fmt: skip
        legend: dict[str, Any] = {}
        for i, delay in enumerate(delays):
            for j, n_traj in enumerate(demos):
                ax = axes[i][j]
                notes = _panel(ax, results, (env_id, delay, n_traj))
                if not notes:
                    ax.set_axis_off()
                    continue
                ax.set_title(
                    f"delay {delay}, {n_traj} demonstrations\n(seeds: {', '.join(notes)})", fontsize=8
                )
                ax.tick_params(labelsize=7)
                ax.set_xlabel("environment steps", fontsize=8)
                ax.set_ylabel("validation return", fontsize=8)
                for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                    legend.setdefault(label, handle)
        _shared_steps_axis([ax for row in axes for ax in row if ax.axison])
        fig.suptitle(f"{env_id}: validation return during training (10 episodes)", fontsize=10)
        fig.legend(legend.values(), legend.keys(), loc="lower center", ncol=min(len(legend), 8), fontsize=7,
                   frameon=False)  # fmt: skip
        fig.tight_layout(rect=(0, 0.06 if len(delays) > 1 else 0.1, 1, 0.95))
        path = figures_dir / f"{env_id.lower()}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def progress_curves(results: Results, figures_dir: Path) -> list[Path]:
    """One PNG per run under way: its validation return so far on an axis to its whole budget, with
    the dataset's expert return and the paper's figure for the same cell, when it has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for folder, status in results.under_way:
        steps, values = _curve(folder)
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        ax.plot(steps, values, color=COLORS.get(status["algo"], "C7"), marker=".", label=status["algo"])
        ax.axhline(status["expert_return"], ls=":", lw=1, color="grey", label="dataset's expert")
        paper = paper_row(status["algo"], status["env_id"], status["delay"], status["n_traj"])
        if paper is not None:
            (mean, _), n = paper
            ax.axhline(
                mean, ls="--", lw=1, color="black", label=f"paper's {status['algo']} (final, {n} demos)"
            )
        ax.set_xlim(0, status["budget"])
        ax.set(xlabel="environment steps", ylabel="validation return (10 episodes)",
               title=f"{status['env_id']}, delay {status['delay']}, {status['n_traj']} demonstrations, "
                     f"seed {status['seed']}: under way")  # fmt: skip
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        name = _progress_figure(
            status["algo"], status["env_id"], status["delay"], status["n_traj"], status["seed"]
        )
        path = Path(figures_dir) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    for stale in set(Path(figures_dir).glob(_progress_figure("*", "*", "*", "*", "*"))) - set(paths):
        stale.unlink()  # a run filed since, or a snapshot dropped
    return paths


def _progress_figure(algo: str, env_id: str, delay: int, n_traj: int | None, seed: int) -> str:
    return f"progress-{algo}-{env_id.lower()}-d{delay}-n{n_traj}-s{seed}.png"


def write_report(results_dir: Path, out: Path, figures_dir: Path, latex: Path) -> int:
    """`idrl report`: the Markdown report at `out` (figures in `figures_dir`) and the LaTeX tables at
    `latex`, from `results_dir` alone; returns the number of figures. `IdrlError`, with nothing
    written, when `results_dir` holds neither filed runs nor runs under way."""
    results = read_results(results_dir)
    if not results.groups and not results.under_way:
        raise IdrlError(
            f"{results_dir} holds no filed runs (runs/<algo>/<dataset>/<run>/eval.json) and no snapshots: "
            "file finished runs with `idrl results add RUN_DIR`, or run `idrl sweep`"
        )
    paths = curves(results, figures_dir)
    progress = progress_curves(results, figures_dir)
    text = render(results, paths, relative_to=Path(out).parent, progress_figures=progress)
    write_text_atomic(Path(out), text)
    write_text_atomic(Path(latex), render_latex(results))
    return len(paths) + len(progress)


def _under_way_lines(results: Results, figures: list[Path], base: Path) -> list[str]:
    runs = results.under_way
    if not runs:
        return []
    lines = ["", "## Runs under way", "",
             "Snapshots of runs not finished yet (`idrl results snapshot RUN_DIR`), apart from the results",
             "above: their returns are on the validation seeds during training, not the report seeds, and a",
             "run becomes a result only when `idrl results add` files it finished. Each folder holds the",
             "run's config and metrics so far; the run resumes from its checkpoint with `--resume` on the",
             "machine that holds it (checkpoints are not in the repository; elsewhere it starts again).", "",
             "| algorithm | task | delay | demos | seed | steps done / budget | latest validation return | "
             "best validation return | expert | paper | snapshot |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for folder, s in runs:
        paper = paper_row(s["algo"], s["env_id"], s["delay"], s["n_traj"])
        cited = "-" if paper is None else f"{paper[0][0]:.2f} +- {paper[0][1]:.2f}"
        latest, best = s["latest_validation"], s["best_validation"]
        lines.append(
            f"| {s['algo']} | {s['env_id']} | {s['delay']} | {s['n_traj']} | {s['seed']} | "
            f"{s['step']:,} / {s['budget']:,} | {latest['return']:.2f} (step {latest['step']:,}) | "
            f"{best['return']:.2f} (step {best['step']:,}) | {s['expert_return']:.2f} | {cited} | "
            f"`{folder.as_posix()}`, {s['taken_at'][:10]}, commit `{(s['git_commit'] or '-')[:10]}` |"
        )
    lines.append("")
    lines += [f"![{p.stem}]({os.path.relpath(p, base)})" for p in figures]
    return lines


def _dataset_lines(groups: dict[tuple, list[dict]]) -> list[str]:
    """Which demonstrations the filed runs learnt from: per dataset id, each content checksum its
    runs recorded, beside the manifest's. A dataset regenerated on another CPU can differ (its
    network policy rounds differently), so runs of one id may have learnt from other bytes."""
    from idrl.data.manifest import read_manifest

    listed = {e.id: e for e in read_manifest()}
    used: dict[str, Counter] = defaultdict(Counter)
    for runs in groups.values():
        for r in runs:
            if "dataset" in r["result"]:
                used[r["result"]["dataset"]][r["result"].get("dataset_checksum")] += 1
    if not used:
        return []
    lines = ["", "## Datasets the runs learnt from", "",
             "Each run's result.json records the content checksum of the dataset it learnt from (runs filed",
             "before that record have none). A standard dataset regenerated on another CPU can differ from",
             "the manifest's bytes (datasets/README.md): such runs learnt from other episodes of the same expert.",
             "", "| dataset | content checksum | runs | in the manifest as |", "|---|---|---:|---|"]  # fmt: skip
    for dataset, counts in sorted(used.items()):
        for checksum, n in sorted(counts.items(), key=lambda kv: kv[0] or ""):
            same = (
                "-"
                if checksum is None or dataset not in listed
                else (listed[dataset].recorded_as(checksum) or "not there")
            )
            lines.append(
                f"| {dataset} | {'not recorded' if checksum is None else f'`{checksum}`'} | {n} | {same} |"
            )
    return lines


def render_latex(results: Results) -> str:
    """The paper-layout tables as LaTeX, from the result files alone."""
    return tables.latex(results.groups)


def render(
    results: Results,
    figures: list[Path] | None = None,
    relative_to: Path | None = None,
    progress_figures: list[Path] | None = None,
) -> str:
    """docs/results.md: one row per (algorithm, task, delay, demonstrations), mean and std over seeds;
    then the runs under way, apart."""
    groups = results.groups
    lines = [
        "# Results",
        "",
        f"Rendered by `idrl report` from the files under `{results.root.as_posix()}/runs/` alone. Each run's final policy was",
        f"evaluated by `idrl results add` on the report seeds ({REPORT_EPISODES} deterministic episodes in the",
        "delayed environment; training validated on other seeds). Commands, configs, commits and hardware",
        'are in each run\'s folder. "Best on validation": the policy each run kept as its best on the validation',
        "seeds during training (`best/`), evaluated on the report seeds. The paper's column is the same algorithm's row in its Table 2 (delay 10,",
        "same number of demonstrations) or else Table 1 (1,000 demonstrations, marked), cited, mean +- std",
        "over its 5 seeds.",
        "",
        "| algorithm | task | delay | demos | seeds | final return (mean +- std over seeds) | best on validation | expert | paper |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for (algo, env_id, delay, n_traj), runs in sorted(
        groups.items(), key=lambda kv: (*kv[0][:3], kv[0][3] or 0)
    ):
        returns = np.array([r["eval"]["return_mean"] for r in runs])
        bests = [r["eval"]["best"]["return_mean"] for r in runs if "best" in r["eval"]]
        best = f"{np.mean(bests):.2f} +- {np.std(bests):.2f}" if len(bests) == len(runs) else "-"
        expert = runs[0]["result"].get("expert_return")
        paper = paper_row(algo, env_id, delay, n_traj)
        cited = "-"
        if paper is not None:
            (mean, std), n = paper
            cited = f"{mean:.2f} +- {std:.2f}" + ("" if n == n_traj else f" ({n} demos)")
        lines.append(
            f"| {algo} | {env_id} | {delay} | {n_traj} | {len(runs)} | {returns.mean():.2f} +- {returns.std():.2f} | "
            f"{best} | {'-' if expert is None else f'{expert:.2f}'} | {cited} |"
        )
    references = list(results.references.values())
    lines += ["", "## In the paper's layout", "",
              "Table 1's layout (by delay, one table per number of demonstrations) and Table 2's (by number of",
              "demonstrations, one table per delay): final return on the report seeds, mean ± std over seeds",
              "(their number in parentheses), the best algorithm of each row in bold."]  # fmt: skip
    lines += tables.markdown(groups, results.references)
    if references:
        lines += [
            "",
            "Reference rows (same seeds): at the uniform-random or zero-action level a policy has learned nothing; "
            "the oracle acts on the undelayed state, an upper reference.",
            "",
        ]
        lines += [
            "| task | delay | uniform random | zero action | oracle (the expert's delay-free teacher) |",
            "|---|---:|---:|---:|---:|",
        ]
        for r in references:
            cells = [
                f"{r['rows'][k]['return_mean']:.2f} +- {r['rows'][k]['return_std']:.2f}"
                if k in r["rows"]
                else "-"
                for k in ("random", "zero-action", "oracle")
            ]
            lines.append(f"| {r['env_id']} | {r['delay']} | {' | '.join(cells)} |")
    lines += _dataset_lines(groups)
    base = Path(relative_to) if relative_to else Path(".")
    if figures:
        lines += ["", "## Learning curves", "",
                  "One grid per task, a panel per delay and number of demonstrations, as in the paper's appendix:",
                  "validation return during training (mean over seeds, band from the lowest to the highest seed);",
                  "dashed: offline methods at their final return; dotted: the reference rows.", ""]  # fmt: skip
        lines += [f"![{p.stem}]({os.path.relpath(p, base)})" for p in figures]
    lines += _under_way_lines(results, progress_figures or [], base)
    if results.variants:
        lines += ["", "## Variants", "",
                  "Runs of other settings or of an earlier rule, filed apart so that the tables above hold the",
                  "current algorithms only; each folder's README says what differs and how its report is made.", ""]  # fmt: skip
        lines += [f"- `{folder.as_posix()}`: {title}" for folder, title in results.variants]
    lines += ["", "Runs:", ""]
    for runs in groups.values():
        for r in runs:
            lines.append(
                f"- `{r['folder'].as_posix()}`: seed {r['result']['seed']}, {r['eval']['return_mean']:.2f} +- "
                f"{r['eval']['return_std']:.2f}, commit `{(r['result'].get('git_commit') or '-')[:10]}`"
            )
    return "\n".join(lines) + "\n"
