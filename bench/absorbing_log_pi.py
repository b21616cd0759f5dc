"""What the old absorbing rule subtracted: log pi^D(0 | 0) of filed IDRL runs' final actors.

Before `disc.absorbing_log_pi: zero`, the AIRL-form logit of an absorbing row (input 0 with the
indicator set, action 0) was R - clamp(log pi^D(0 | 0), -10, 10). This reads the exported actor of
every filed run under RESULTS/runs/idrl and writes, per run, that log density, its clamped value
(the logit's lift on absorbing rows), and for scale the mean log density the same actor gives the
expert's own actions at the expert's states (on 2,000 transitions of the run's dataset).

    python bench/absorbing_log_pi.py --results results/variants/absorbing-log-pi-policy \
        --out results/variants/absorbing-log-pi-policy/absorbing-log-pi.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from idrl.data.loader import load_dataset
from idrl.data.samplers import AugmentedSampler
from idrl.policy import load_policy
from idrl.provenance import bench_header, bench_record, git_commit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results/variants/absorbing-log-pi-policy")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    record = bench_record("absorbing-log-pi", git_commit(), 1)
    rows = []
    for run in sorted(Path(args.results).glob("runs/idrl/*/*")):
        result = json.loads((run / "result.json").read_text())
        actor = load_policy(run / "policy").actor
        x = torch.zeros(1, actor.trunk[0].in_features)
        clamp = json.loads((run / "config.json").read_text())["disc"]["log_pi_clamp"]
        with torch.no_grad():
            absorbing = actor.log_prob(x, torch.zeros(1, result.get("act_dim", 1)))[0].item()
            batch = AugmentedSampler(load_dataset(result["dataset"]), seed=0).sample(2000)
            expert = actor.log_prob(batch.x, batch.action).mean().item()
        rows.append({"run": str(run), "delay": result["delay"], "seed": result["seed"],
                     "log_pi_absorbing": absorbing, "logit_lift": -float(np.clip(absorbing, -clamp, clamp)),
                     "mean_log_pi_expert": expert})  # fmt: skip
    out = {**record, "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=2))
    lines = bench_header("log pi^D(0 | 0): what the old absorbing rule subtracted", out)
    lines += ["", "| run | D | seed | log pi(0\\|0) | lift of the absorbing logit | mean log pi of expert actions |",
              "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {Path(r['run']).parent.name}/{Path(r['run']).name} | {r['delay']} | {r['seed']} | "
                     f"{r['log_pi_absorbing']:.1f} | {r['logit_lift']:+.2f} | {r['mean_log_pi_expert']:.2f} |")  # fmt: skip
    Path(args.out).with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
