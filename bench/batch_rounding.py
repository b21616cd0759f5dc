"""Does a policy's evaluation depend on how many environments step together? (It can: rounding.)

A network policy acts on the observations of all vector environments as one batch, and a batch's
matrix products round differently from one row's. This measures, for one policy, the largest
difference between its batched and its row-by-row actions on the same observations, and its returns
over the same episodes (report seed set) evaluated with each `--num-envs`.

    python bench/batch_rounding.py --policy idrl/experts/teachers/walker2d-v4-s0 --num-envs 1 20 \\
        --out results/bench-batch-rounding.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--policy", type=Path, required=True, help="a policy folder")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 20])
    parser.add_argument("--out", type=Path, default=Path("results/bench-batch-rounding.json"))
    args = parser.parse_args()

    import numpy as np
    import torch

    from idrl.experts.zoo import REPORT_SEED
    from idrl.policy import load_policy
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.evaluate import evaluate

    torch.set_num_threads(1)
    commit = git_commit()
    policy = load_policy(args.policy)
    spec = policy.spec
    obs = np.random.default_rng(0).standard_normal((max(args.num_envs), spec.obs_dim)).astype(np.float32)
    batched = policy.act(obs)
    one_by_one = np.concatenate([policy.act(obs[i : i + 1]) for i in range(len(obs))])
    rows = []
    for k in args.num_envs:
        result = evaluate(policy, spec.env_id, spec.delay, args.episodes, REPORT_SEED, num_envs=k)
        rows.append({"num_envs": k, "mean": result.mean, "std": result.std, "returns": list(result.returns)})
        print(k, result.mean, result.std)

    result = {**bench_record("batch-rounding", commit, 1), "policy": str(args.policy), "env_id": spec.env_id,
              "delay": spec.delay, "episodes": args.episodes, "seed_set": REPORT_SEED,
              "max_action_difference": float(np.abs(batched - one_by_one).max()),
              "rows_compared": len(obs), "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Batched actions round differently: returns by number of environments", result),
        f"Policy `{args.policy}` ({spec.env_id}, delay {spec.delay}). Largest difference between its "
        f"batched and row-by-row actions on {len(obs)} standard-normal observations: "
        f"{result['max_action_difference']:.3g}.",
        f"Returns over the same {args.episodes} deterministic episodes (report seed set {REPORT_SEED}):",
        "",
        "| environments stepped together | return (mean +- std) | lowest episode return |",
        "|---:|---:|---:|",
        *(f"| {r['num_envs']} | {r['mean']:.2f} +- {r['std']:.2f} | {min(r['returns']):.2f} |" for r in rows),
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
