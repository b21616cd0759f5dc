"""Does a teacher that acts well on noisy states act well on a belief's predicted state?

A VDPO expert's ceiling is its teacher acting on the belief's predicted s_t
(bench/belief_return.py). This measures, delay-free on the validation seeds, each `--teachers`
policy acting on s_t plus Gaussian noise of `--sigma` state stds per dimension, independent from
step to step and AR(1)-correlated (`--rho`), beside the error of a VDPO run's own belief on its
last rows in the same units (the noise a teacher trained with `--state-noise` learns to bear
has that scale). Put beside bench/belief_return.py's "teacher on the belief" for the same
teachers, it tells whether the belief's errors hurt as Gaussian noise of their size does.

    python bench/teacher_noise.py --checkpoint runs/experts/halfcheetah-v4/vdpo-rollout-d10-s0/checkpoint.pt \\
        --teachers idrl/experts/teachers/halfcheetah-v4-s0 runs/experts/halfcheetah-v4/teacher-noise0.4-s0/best \\
        --out results/bench-teacher-noise.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--checkpoint", type=Path, required=True, help="a rollout-belief VDPO run's checkpoint.pt"
    )
    parser.add_argument("--teachers", type=Path, nargs="+", required=True, help="teacher policy folders")
    parser.add_argument("--sigma", type=float, default=0.4, help="noise std, in state stds")
    parser.add_argument(
        "--rho", type=float, default=0.9, help="the correlated noise's step-to-step correlation"
    )
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--test-rows", type=int, default=20_000)
    parser.add_argument("--out", type=Path, default=Path("results/bench-teacher-noise.json"))
    args = parser.parse_args()

    import numpy as np
    import torch
    from vdpo_rows import load_rows

    from idrl.envs import make_env
    from idrl.policy import ActorPolicy, load_policy
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.evaluate import EVAL_SEED_BASE
    from idrl.train.loop import VALIDATION_SEED

    torch.set_num_threads(1)
    commit = git_commit()
    data = load_rows(args.checkpoint, args.test_rows)
    config, obs_dim, delay = data.config, data.obs_dim, data.config.delay
    true = data.test_w.view(-1, delay, obs_dim)[:, -1]
    std = data.train_w.view(-1, delay, obs_dim)[:, -1].std(0)  # of s_t where the delayed policy goes
    with torch.no_grad():
        error = (data.own_belief().predict(data.test_x)[:, -1] - true) / std
    rms = error.pow(2).mean(0).sqrt()

    def episodes(teacher: ActorPolicy, rho: float | None) -> list[float]:
        """Delay-free episodes of `teacher` on s_t + sigma * std * noise (None: no noise)."""
        returns = []
        for i in range(args.episodes):
            rng = np.random.default_rng(i)
            env = make_env(config.env_id, 0, observation="delayed")
            obs, _ = env.reset(seed=EVAL_SEED_BASE + VALIDATION_SEED * 10_000 + i)
            noise, done, ret = rng.standard_normal(obs_dim), False, 0.0
            while not done:
                seen = obs
                if rho is not None:
                    noise = rho * noise + np.sqrt(1 - rho**2) * rng.standard_normal(obs_dim)
                    seen = obs + args.sigma * std.numpy() * noise
                action = teacher.act(seen[None].astype(np.float32))[0]
                obs, reward, terminated, truncated, _ = env.step(action)
                ret, done = ret + float(reward), terminated or truncated
            returns.append(ret)
            env.close()
        return returns

    conditions = {"none": None, "independent": 0.0, f"AR(1), rho {args.rho:g}": args.rho}
    rows = []
    for folder in args.teachers:
        teacher = load_policy(folder)
        row: dict[str, object] = {"teacher": str(folder)}
        for name, rho in conditions.items():
            returns = episodes(teacher, rho)
            row[name] = {"mean": float(np.mean(returns)), "std": float(np.std(returns))}
        print(row)
        rows.append(row)

    result = {**bench_record("teacher-noise", commit, 1), "checkpoint": str(args.checkpoint),
              "checkpoint_step": data.state["step"], "env_id": config.env_id, "delay": delay,
              "sigma": args.sigma, "rho": args.rho, "episodes": args.episodes, "seed_set": VALIDATION_SEED,
              "belief_rms_error_per_dim": rms.tolist(), "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Teachers on noisy states", result),
        f"{config.env_id}, delay-free, {args.episodes} deterministic episodes on validation seed set "
        f"{VALIDATION_SEED} (mean +- std): each teacher acts on s_t plus Gaussian noise of {args.sigma:g} "
        "state stds per dimension, independent from step to step or AR(1)-correlated. State stds: of s_t "
        f"in the rows of `{args.checkpoint}` (step {data.state['step']}).",
        f"That run's own belief (which trained on every row) errs on its last {args.test_rows} rows by "
        f"{rms.mean().item():.2f} state stds at s_t (root mean square, mean over dimensions; from "
        f"{rms.min().item():.2f} to {rms.max().item():.2f} by dimension).",
        "",
        "| teacher | " + " | ".join(f"noise: {name}" for name in conditions) + " |",
        "|---|" + "---:|" * len(conditions),
    ]
    for r in rows:
        cells = [f"{r[name]['mean']:.2f} +- {r[name]['std']:.2f}" for name in conditions]
        lines.append(f"| `{r['teacher']}` | " + " | ".join(cells) + " |")
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
