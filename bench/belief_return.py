"""Is a VDPO expert held back by its belief or by its distillation? Returns that tell them apart.

A VDPO expert with its own belief (rollout or direct) acts on x_t and its belief's predicted s_t.
This evaluates, in the delayed environment, on the report seed set (never used for selection):

* the expert itself (its policy folder);
* the teacher acting on the expert's predicted s_t: what a perfect distillation of the teacher
  onto that belief would reach, so the belief's own ceiling;
* the teacher on the true s_t, read from the simulator: the ceiling of any delayed policy.

If the second is far above the first, the distillation is the bottleneck; if it is near the first,
a better belief is needed. `--teachers` puts other teachers (one trained with state noise, say) in
place of each expert's own on the last two, a row each: how much better they act on the same beliefs.

    python bench/belief_return.py --policy runs/experts/halfcheetah-v4/vdpo-rollout-d10-s0/best \\
        --out results/bench-belief-return.json
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--policy", type=Path, nargs="+", required=True, help="VDPO policy folders with a belief"
    )
    parser.add_argument(
        "--teachers",
        type=Path,
        nargs="+",
        default=None,
        help="teacher policy folders [default: each expert's own, named in its run's config.json; "
        "give them for a shipped expert]",
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument(
        "--seed-set", choices=["report", "validation"], default="report",
        help="evaluation seeds: validation ones for a comparison that chooses what to train next",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("results/bench-belief-return.json"))
    args = parser.parse_args()

    import torch

    from idrl.delay import ObservationMode
    from idrl.envs import make_env
    from idrl.experts.zoo import REPORT_SEED
    from idrl.policy import ActorPolicy, load_policy
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.evaluate import EVAL_SEED_BASE, evaluate
    from idrl.train.loop import VALIDATION_SEED

    torch.set_num_threads(1)
    commit = git_commit()
    seed_set = REPORT_SEED if args.seed_set == "report" else VALIDATION_SEED

    class TeacherOnBelief:
        """The teacher's mean action at the expert's predicted s_t."""

        observation = ObservationMode.AUGMENTED
        checkpoint_hash = None

        def __init__(self, expert: ActorPolicy, teacher: ActorPolicy) -> None:
            self.expert, self.teacher, self.name = expert, teacher, "teacher-on-belief"

        @torch.no_grad()
        def act(self, obs: np.ndarray, rngs: Sequence[np.random.Generator] = ()) -> np.ndarray:
            predicted = self.expert.actor.belief.predict(torch.as_tensor(obs, dtype=torch.float32))
            return self.teacher.actor.mean_action(predicted[..., -1, :]).numpy().astype(np.float32)

    def teacher_on_truth(teacher: ActorPolicy, env_id: str, delay: int) -> list[float]:
        """Episodes of the teacher acting on the true state the delayed environment reports."""
        returns = []
        for i in range(args.episodes):
            env = make_env(env_id, delay, observation="augmented")
            _, info = env.reset(seed=EVAL_SEED_BASE + seed_set * 10_000 + i)
            done, ret = False, 0.0
            while not done:
                action = teacher.act(info["state"][None])[0]
                _, reward, terminated, truncated, info = env.step(action)
                ret, done = ret + float(reward), terminated or truncated
            returns.append(ret)
            env.close()
        return returns

    rows = []
    for folder in args.policy:
        expert = load_policy(folder)
        if expert.spec.belief is None:
            raise SystemExit(f"{folder}: this policy has no belief of its own (head belief or none)")
        env_id, delay = expert.spec.env_id, expert.spec.delay
        own = evaluate(expert, env_id, delay, args.episodes, seed_set)
        teachers = args.teachers or [Path(json.loads((folder.parent / "config.json").read_text())["teacher"])]
        for teacher_dir in teachers:
            teacher = load_policy(teacher_dir)
            row = {"policy": str(folder), "teacher": str(teacher_dir), "env_id": env_id, "delay": delay,
                   "belief": expert.spec.belief, "expert": {"mean": own.mean, "std": own.std}}  # fmt: skip
            on_belief = evaluate(TeacherOnBelief(expert, teacher), env_id, delay, args.episodes, seed_set)
            row["teacher_on_belief"] = {"mean": on_belief.mean, "std": on_belief.std}
            truth = teacher_on_truth(teacher, env_id, delay)
            row["teacher_on_truth"] = {"mean": float(np.mean(truth)), "std": float(np.std(truth))}
            print(row)
            rows.append(row)

    result = {**bench_record("belief-return", commit, 1), "episodes": args.episodes,
              "seed_set": seed_set, "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("A VDPO expert's belief: its ceiling in return", result),
        f"Returns over {args.episodes} deterministic episodes in the delayed environment, {args.seed_set} "
        f"seed set {seed_set} (mean +- std). Teacher on the belief: the teacher's action at the expert's "
        "predicted s_t; teacher on the truth: at the true s_t.",
        "",
        "| task | delay | belief | policy | teacher | expert | teacher on the belief | teacher on the truth |",
        "|---|---:|---|---|---|---:|---:|---:|",
    ]
    for r in rows:
        cells = [
            f"{r[k]['mean']:.2f} +- {r[k]['std']:.2f}"
            for k in ("expert", "teacher_on_belief", "teacher_on_truth")
        ]
        lines.append(
            f"| {r['env_id']} | {r['delay']} | {r['belief']} | `{r['policy']}` | `{r['teacher']}` | "
            + " | ".join(cells)
            + " |"
        )
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
