"""Would a larger delayed policy distil the teacher better? Offline students on a VDPO run's rows.

A VDPO expert with its own belief (rollout or direct) is cloned toward the teacher's action
distribution at the true s_t, given x_t and its belief's predicted s_t. This trains fresh students,
one per `--hidden` width, on the rows of such a run's checkpoint (the x_t and true s_{t-D+1..t} its
delayed policy collected) with the run's own belief frozen, on the same batches for the same number
of steps, and measures on held-out rows (the run's last `--test-rows`, never trained on) the KL
the run minimises, KL(student(x_t, predicted s_t) || teacher(true s_t)). The run's own student (trained
on every row, the held-out ones included) is listed too.

    python bench/student_capacity.py --checkpoint runs/experts/halfcheetah-v4/vdpo-rollout-d10-s0/checkpoint.pt \\
        --hidden 256,256 512,512 --out results/bench-student-capacity.json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--checkpoint", type=Path, required=True, help="a VDPO run's checkpoint.pt (own belief)"
    )
    parser.add_argument("--hidden", nargs="+", default=["256,256", "512,512"], help="student layer widths")
    parser.add_argument("--steps", type=int, default=30_000, help="gradient steps per student")
    parser.add_argument("--test-rows", type=int, default=20_000)
    parser.add_argument("--out", type=Path, default=Path("results/bench-student-capacity.json"))
    args = parser.parse_args()

    import numpy as np
    import torch
    from vdpo_rows import load_rows

    from idrl.experts.vdpo import gaussian_kl
    from idrl.policy import ActorPolicy, load_policy
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.updates import gradient_step

    torch.set_num_threads(1)
    commit = git_commit()
    run_dir = args.checkpoint.parent
    own = load_policy(run_dir / "best")  # its spec; the weights come from the checkpoint
    if own.spec.belief is None:
        raise SystemExit(f"{run_dir}: this run has no belief of its own (head belief)")
    data = load_rows(args.checkpoint, args.test_rows)
    config, state, teacher, obs_dim = data.config, data.state, data.teacher, data.obs_dim
    train_x, train_w, test_x, test_w = data.train_x, data.train_w, data.test_x, data.test_w
    own.actor.load_state_dict(state["actor"])  # the run's student and belief at its checkpoint
    with torch.no_grad():  # the frozen belief's s_t and the teacher's target, once for all students
        predict = own.actor.belief.predict
        train_p = torch.cat([predict(c)[:, -1] for c in train_x.split(50_000)])
        test_p = predict(test_x)[:, -1]
        train_t = teacher.distribution_params(train_w[:, -obs_dim:])
        test_t = teacher.distribution_params(test_w[:, -obs_dim:])

    def held_out_kl(actor: torch.nn.Module) -> float:
        with torch.no_grad():
            return gaussian_kl(*actor.head(actor.features_given(test_x, test_p)), *test_t).mean().item()

    rows = [{"model": f"the run's own ({'-'.join(map(str, own.spec.hidden))}, step {state['step']}, all rows)",
             "held_out_kl": held_out_kl(own.actor)}]  # fmt: skip
    for text in args.hidden:
        hidden = tuple(int(w) for w in text.split(","))
        torch.manual_seed(0)
        spec = replace(own.spec, hidden=hidden)
        student = ActorPolicy.build(spec).actor.train()
        student.belief.load_state_dict(own.actor.belief.state_dict())
        params = [p for name, p in student.named_parameters() if not name.startswith("belief.")]
        opt = torch.optim.Adam(params, lr=config.lr, fused=True)
        rng = np.random.default_rng(1)  # the same batches for every student
        start = time.perf_counter()
        for _ in range(args.steps):
            idx = torch.from_numpy(rng.integers(0, len(train_x), size=config.batch_size))
            mean, log_std = student.head(student.features_given(train_x[idx], train_p[idx]))
            kl = gaussian_kl(mean, log_std, train_t[0][idx], train_t[1][idx]).mean()
            gradient_step(opt, kl)
        ms = 1000 * (time.perf_counter() - start) / args.steps
        rows.append({"model": f"{'-'.join(map(str, hidden))} student, {args.steps} steps", "hidden": hidden,
                     "ms_per_step": ms, "held_out_kl": held_out_kl(student)})  # fmt: skip
        print(rows[-1])

    result = {**bench_record("student-capacity", commit, 1), "checkpoint": str(args.checkpoint),
              "checkpoint_step": state["step"], "env_id": config.env_id, "delay": config.delay,
              "steps": args.steps, "batch_size": config.batch_size, "lr": config.lr,
              "test_rows": args.test_rows, "train_rows": len(train_x), "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Delayed students of other widths, distilled offline", result),
        f"{config.env_id}, delay {config.delay}: rows of `{args.checkpoint}` (step {state['step']}), the "
        f"last {args.test_rows} held out; fresh students trained {args.steps} steps (batch {config.batch_size}, "
        f"lr {config.lr}) on the same batches of the other {len(train_x)} rows, with the run's belief frozen.",
        "KL: KL(student(x_t, predicted s_t) || teacher(true s_t)), mean over held-out rows (what VDPO minimises).",
        "",
        "| student | ms per step | held-out KL |",
        "|---|---:|---:|",
    ]
    for r in rows:
        ms = f"{r['ms_per_step']:.1f}" if "ms_per_step" in r else "-"
        lines.append(f"| {r['model']} | {ms} | {r['held_out_kl']:.2f} |")
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
