"""The paper's table layouts (Table 1: by delay; Table 2: by demonstrations), normalised scores, and
the interquartile mean with stratified bootstrap intervals (as rliable does), in Markdown and LaTeX.

Input: the filed runs grouped by (algorithm, task, delay, demonstrations), as `report.read_results`
returns them, and the reference rows. Every figure comes from those files.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

ORDER = ("bc", "airl", "dac", "idrl", "bc-aug", "idrl-noaux", "idrl+bf16")  # the paper's columns first
BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0

Groups = dict[tuple, list[dict[str, Any]]]


def _algos(groups: Groups) -> list[str]:
    present = {key[0] for key in groups}
    return [a for a in ORDER if a in present] + sorted(present - set(ORDER))


def _cell(runs: list[dict[str, Any]]) -> tuple[float, str]:
    returns = np.array([r["eval"]["return_mean"] for r in runs])
    return returns.mean(), f"{returns.mean():.2f} ± {returns.std():.2f} ({len(runs)})"


def layout_rows(groups: Groups, by: str) -> dict[Any, list[tuple[tuple, list[str], set[int]]]]:
    """Tables keyed by demonstrations (`by="delay"`, Table 1) or by delay (`by="demos"`, Table 2); each
    a list of (row key, cells: expert then one per algorithm, the cells holding the row's best mean)."""
    algos = _algos(groups)
    settings = sorted({k[1:] for k in groups}, key=lambda s: (s[0], s[1], s[2] or 0))
    tables: dict[Any, list] = defaultdict(list)
    for env_id, delay, n_traj in settings:
        table, row = (n_traj, (env_id, delay)) if by == "delay" else (delay, (env_id, n_traj))
        found = [groups.get((a, env_id, delay, n_traj)) for a in algos]
        expert = next(r for r in found if r)[0]["result"].get("expert_return")
        cells = [_cell(r) if r else (-np.inf, "-") for r in found]
        top = max(c[0] for c in cells)
        best = {i + 1 for i, c in enumerate(cells) if c[0] == top} if len(cells) > 1 else set()
        tables[table].append(
            (row, ["-" if expert is None else f"{expert:.2f}"] + [c[1] for c in cells], best)
        )
    return dict(tables)


def normalised_scores(groups: Groups, references: dict[tuple, dict]) -> dict[str, dict[tuple, np.ndarray]]:
    """Per algorithm and setting, each seed's (R - R_random) / (R_expert - R_random): R_random from the
    reference rows (report seeds), R_expert the dataset's expert return. Settings lacking either are left out."""
    scores: dict[str, dict[tuple, np.ndarray]] = defaultdict(dict)
    for (algo, env_id, delay, n_traj), runs in groups.items():
        ref = references.get((env_id, delay))
        expert = runs[0]["result"].get("expert_return")
        if ref is None or expert is None or "random" not in ref["rows"]:
            continue
        low = ref["rows"]["random"]["return_mean"]
        returns = np.array([r["eval"]["return_mean"] for r in runs])
        scores[algo][env_id, delay, n_traj] = (returns - low) / (expert - low)
    return dict(scores)


def iqm(values: np.ndarray) -> float:
    """The mean of the middle half (the interquartile mean), robust to a few failed or lucky seeds."""
    values = np.sort(np.asarray(values, dtype=float))
    n = len(values)
    low, high = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(values[low:high].mean()) if high > low else float(values.mean())


def iqm_interval(by_setting: dict[tuple, np.ndarray]) -> tuple[float, float, float, int]:
    """IQM over every run and its 95% stratified bootstrap interval (seeds resampled within each setting)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    strata = [np.asarray(v) for _, v in sorted(by_setting.items(), key=lambda kv: str(kv[0]))]
    point = iqm(np.concatenate(strata))
    boots = [
        iqm(np.concatenate([s[rng.integers(0, len(s), len(s))] for s in strata])) for _ in range(BOOTSTRAP)
    ]
    low, high = np.percentile(boots, [2.5, 97.5])
    return point, float(low), float(high), sum(len(s) for s in strata)


def markdown(groups: Groups, references: dict[tuple, dict]) -> list[str]:
    algos = _algos(groups)
    header = ["expert", *algos]
    lines: list[str] = []
    for by, title, first in (("delay", "demonstrations", "delay"), ("demos", "delay", "demos")):
        for key, rows in sorted(layout_rows(groups, by).items(), key=lambda kv: kv[0] or 0):
            lines += [
                "",
                f"### By {first}: {key} {title}" if by == "delay" else f"### By demonstrations: delay {key}",
                "",
            ]
            lines += [f"| task | {first} | {' | '.join(header)} |", "|---|---:|" + "---:|" * len(header)]
            for (env_id, second), cells, best in rows:
                shown = [f"**{c}**" if i in best else c for i, c in enumerate(cells)]
                lines.append(f"| {env_id} | {second} | {' | '.join(shown)} |")
    scores = normalised_scores(groups, references)
    if scores:
        lines += ["", "### Aggregate: normalised score", "",
                  "(R - R_random) / (R_expert - R_random) per run; interquartile mean over all runs of an algorithm",
                  f"with its 95% stratified bootstrap interval ({BOOTSTRAP} resamples of the seeds within each setting).", "",
                  "| algorithm | runs | settings | IQM | 95% interval |", "|---|---:|---:|---:|---:|"]  # fmt: skip
        for algo in [a for a in algos if a in scores]:
            point, low, high, n = iqm_interval(scores[algo])
            lines.append(f"| {algo} | {n} | {len(scores[algo])} | {point:.3f} | [{low:.3f}, {high:.3f}] |")
    return lines


def latex(groups: Groups) -> str:
    """The two layouts as LaTeX (booktabs) tables, best mean per row in bold."""
    algos = _algos(groups)
    out = ["% Written by `idrl report --latex` from the result files.", "% \\usepackage{booktabs}"]
    for by, label in (("delay", "Delay"), ("demos", "\\#Traj")):
        for key, rows in sorted(layout_rows(groups, by).items(), key=lambda kv: kv[0] or 0):
            caption = f"{key} demonstrations" if by == "delay" else f"delay {key}"
            out += ["\\begin{table}[tb]", "\\centering", f"\\caption{{Return, mean $\\pm$ std over seeds (seeds in parentheses); {caption}.}}",
                    "\\begin{tabular}{@{}ll" + "r" * (len(algos) + 1) + "@{}}", "\\toprule",
                    f"Task & {label} & Expert & " + " & ".join(a.upper() if a != "idrl" else "IDRL" for a in algos) + " \\\\",
                    "\\midrule"]  # fmt: skip
            for (env_id, second), cells, best in rows:
                tex = [c.replace("±", "$\\pm$") for c in cells]
                tex = [f"\\textbf{{{c}}}" if i in best else c for i, c in enumerate(tex)]
                out.append(f"\\texttt{{{env_id}}} & {second} & " + " & ".join(tex) + " \\\\")
            out += ["\\bottomrule", "\\end{tabular}", "\\end{table}", ""]
    return "\n".join(out) + "\n"
