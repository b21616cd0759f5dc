"""Does training the rollout belief on its whole rollout, not on one step, make its s_t better?

The rollout belief (`idrl.nets.RolloutBelief`) predicts s_t by applying a one-step model D times,
and the delayed policy sees that prediction; trained on one-step errors (`belief_horizon` 1, the
default), its errors compound over the D steps. This trains fresh belief models, one per
`--horizons` value (and `--hidden` width), on the same rows of a VDPO rollout run's checkpoint (the x_t and true
s_{t-D+1..t} its delayed policy collected), with the same batches and the same number of steps, and
measures on held-out rows (the run's last `--test-rows`, never trained on) the error of each
predicted step in units of each state's std, and what it costs the policy: the KL between the
teacher's action distributions at the predicted and at the true s_t (the run's KL target is
the teacher at the true s_t). The belief the run itself trained (one-step, on every row, the
held-out ones included) is listed too.

    python bench/belief_horizon.py --checkpoint runs/experts/halfcheetah-v4/vdpo-rollout-d10-s0/checkpoint.pt \\
        --out results/bench-belief-horizon.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--checkpoint", type=Path, required=True, help="a rollout-belief VDPO run's checkpoint.pt"
    )
    parser.add_argument("--horizons", type=int, nargs="+", default=[1, 10])
    parser.add_argument(
        "--kinds",
        nargs="+",
        default=["rollout"],
        choices=["rollout", "direct", "transformer"],
        help="belief models (direct and transformer ones train on the whole window: --horizons apply to rollout only)",
    )
    parser.add_argument(
        "--hidden",
        nargs="+",
        default=None,
        help="belief layer widths to compare, e.g. 256,256 512,512 [the run's]",
    )
    parser.add_argument("--steps", type=int, default=5000, help="gradient steps per model")
    parser.add_argument("--test-rows", type=int, default=20_000)
    parser.add_argument("--out", type=Path, default=Path("results/bench-belief-horizon.json"))
    args = parser.parse_args()

    import numpy as np
    import torch
    from vdpo_rows import load_rows

    from idrl.experts.vdpo import gaussian_kl
    from idrl.nets import BELIEFS, Belief
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.updates import gradient_step

    torch.set_num_threads(1)
    commit = git_commit()
    data = load_rows(args.checkpoint, args.test_rows)
    config, state, teacher, obs_dim = data.config, data.state, data.teacher, data.obs_dim
    train_x, train_w, test_x, test_w = data.train_x, data.train_w, data.test_x, data.test_w
    delay, act_dim = config.delay, teacher.action_scale.shape[-1]

    def measure(belief: Belief) -> dict[str, object]:
        with torch.no_grad():
            predicted = belief.predict(test_x)
            true = test_w.view(len(test_w), delay, obs_dim)
            per_step = (((predicted - true) / belief.state_std) ** 2).mean((0, 2))
            at_prediction = teacher.distribution_params(predicted[:, -1])
            at_truth = teacher.distribution_params(true[:, -1])
            kl = gaussian_kl(*at_prediction, *at_truth).mean()
        return {"mse_per_step": per_step.tolist(), "teacher_kl_at_prediction": kl.item()}

    rows = []
    own = data.own_belief()
    rows.append(
        {"model": f"the run's own (one-step, {state['step']} steps of updates, all rows)", **measure(own)}
    )
    widths = (
        [tuple(int(w) for w in h.split(",")) for h in args.hidden] if args.hidden else [config.belief_hidden]
    )
    models = [
        (kind, h, k if kind == "rollout" else delay)
        for kind in args.kinds
        for h in widths
        for k in (args.horizons if kind == "rollout" else [delay])
    ]
    for kind, hidden, horizon in models:
        torch.manual_seed(0)
        belief = BELIEFS[kind](obs_dim, act_dim, delay, hidden)
        sample = np.random.default_rng(0).integers(
            0, len(train_x), size=min(len(train_x), config.belief_scale_rows)
        )
        belief.fit_scale(train_x[sample], train_w[sample])
        opt = torch.optim.Adam(belief.parameters(), lr=config.lr, fused=True)
        rng = np.random.default_rng(1)  # the same batches for every horizon
        start = time.perf_counter()
        for _ in range(args.steps):
            idx = torch.from_numpy(rng.integers(0, len(train_x), size=config.batch_size))
            gradient_step(opt, belief.loss(train_x[idx], train_w[idx], horizon))
        ms = 1000 * (time.perf_counter() - start) / args.steps
        rows.append({"model": f"{kind}, {'-'.join(map(str, hidden))} net, horizon {horizon}, {args.steps} steps",
                     "kind": kind, "hidden": hidden, "horizon": horizon, "ms_per_step": ms,
                     **measure(belief)})  # fmt: skip
        print(rows[-1]["model"], f"{ms:.1f} ms/step", rows[-1]["teacher_kl_at_prediction"])

    result = {**bench_record("belief-horizon", commit, 1), "checkpoint": str(args.checkpoint),
              "checkpoint_step": state["step"], "env_id": config.env_id, "delay": delay, "steps": args.steps,
              "batch_size": config.batch_size, "lr": config.lr, "test_rows": args.test_rows,
              "train_rows": len(train_x), "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header(f"Belief models ({', '.join(args.kinds)}): loss horizon and width", result),
        f"{config.env_id}, delay {delay}: rows of `{args.checkpoint}` (step {state['step']}), the last "
        f"{args.test_rows} held out; fresh models trained {args.steps} steps (batch {config.batch_size}, "
        f"lr {config.lr}) on the same batches of the other {len(train_x)} rows.",
        "Error: squared, in units of each state's std, mean over dimensions and held-out rows. KL: between the",
        "teacher's action distributions at the predicted and the true s_t (how far acting as the teacher "
        "would on the prediction lands from the policy's target).",
        "",
        "| model | ms per step | error at step 1 | error at step D/2 | error at step D (s_t) | teacher KL at the prediction |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        err = r["mse_per_step"]
        ms = f"{r['ms_per_step']:.1f}" if "ms_per_step" in r else "-"
        lines.append(f"| {r['model']} | {ms} | {err[0]:.4f} | {err[delay // 2 - 1]:.4f} | {err[-1]:.4f} | "
                     f"{r['teacher_kl_at_prediction']:.2f} |")  # fmt: skip
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
