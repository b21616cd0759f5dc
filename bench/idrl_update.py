"""Where one IDRL update spends its time, and whether bfloat16 autocast or torch.compile pays.

Times, on Hopper-v4 with delay 5 (a small random-policy dataset: the data do not change the cost),
the parts of `IDRLAgent._update` called one by one (the discriminator step with its log pi terms;
the n-step window batch; the AD-SAC step, whose rewards for 3 x 256 rows the frozen discriminator
computes), the whole update in float32 and under bf16 autocast, an actor-loss step (the actor
and both critics forward and backward) eager against `torch.compile`d, in float32 and bf16, and the
twin critics as two MLPs against one batched network. Each
figure is the median of `--repeats` timed blocks of `--n` calls, interleaved so that a change of the
machine's load hits all alike; the load average is recorded.

    python bench/idrl_update.py --out results/bench-idrl-update.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench-idrl-update.json"))
    parser.add_argument("--n", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    import numpy as np
    import torch
    from hopper_setup import hopper_agent, random_hopper_dataset

    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.idrl_trainer import IDRLAgent

    torch.set_num_threads(1)
    torch.manual_seed(0)
    commit = git_commit()
    path = random_hopper_dataset()
    rng = np.random.default_rng(0)

    def agent(bf16: bool) -> IDRLAgent:
        return hopper_agent(path, rng, bf16=bf16)

    fp32, bf16 = agent(False), agent(True)
    cfg = fp32.config.adsac

    def disc_step(a: IDRLAgent) -> None:
        a.discriminator_step(rng)

    def windows(a: IDRLAgent) -> None:
        a.replay.windows(a.replay.sample_rows(cfg.batch_size, rng), cfg.n_step)

    batch, valid = fp32.replay.windows(fp32.replay.sample_rows(cfg.batch_size, rng), cfg.n_step)

    step = [0]

    def adsac_step(a: IDRLAgent) -> None:
        step[0] += 1
        a.adsac.update(batch, valid, fp32.reward, step[0], rng)

    def whole(a: IDRLAgent) -> Callable[[], None]:
        return lambda: (step.__setitem__(0, step[0] + 1), a.update(step[0], rng))

    # The actor-loss step, eager and compiled
    actor, critic = fp32.adsac.actor, fp32.adsac.critic
    opt = torch.optim.Adam(actor.parameters(), fused=True)
    x, x_tau = batch["x"][:, 0], torch.cat([batch["x_tau"][:, 0], batch["absorbing"][:, :1]], -1)

    def actor_loss(x: torch.Tensor, x_tau: torch.Tensor) -> torch.Tensor:
        a, log_prob = actor.sample(x)
        return (0.1 * log_prob - torch.min(*critic(x_tau, a))).mean()

    def actor_step(loss_fn: Callable, autocast: bool) -> Callable[[], None]:
        def run() -> None:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
                loss = loss_fn(x, x_tau).float()
            opt.zero_grad()
            loss.backward()
            opt.step()

        return run

    # Twin critics: two MLPs (idrl's TwinQ) against one batched network (the layers' two weight
    # matrices stacked, one baddbmm each), forward and backward on the same batch
    twin = fp32.adsac.critic
    layers = [[m for m in net if isinstance(m, torch.nn.Linear)] for net in (twin.q1, twin.q2)]
    stacked_w = [torch.stack([a.weight.T, b.weight.T]).requires_grad_() for a, b in zip(*layers, strict=True)]
    stacked_b = [
        torch.stack([a.bias, b.bias])[:, None].requires_grad_() for a, b in zip(*layers, strict=True)
    ]
    critic_x = torch.cat([x_tau, batch["action"][:, 0]], -1)

    def twin_step() -> None:
        q1, q2 = twin.q1(critic_x), twin.q2(critic_x)
        (q1.sum() + q2.sum()).backward()

    def batched_twin_step() -> None:
        h = critic_x.expand(2, -1, -1)
        for i, (w, b) in enumerate(zip(stacked_w, stacked_b, strict=True)):
            h = torch.baddbmm(b, h, w)
            h = torch.relu(h) if i < len(stacked_w) - 1 else h
        h.sum().backward()

    compiled = torch.compile(actor_loss)
    started = time.perf_counter()
    for autocast in (False, True):
        for _ in range(3):
            actor_step(compiled, autocast)()
    compile_s = time.perf_counter() - started

    cases: dict[str, Callable[[], None]] = {
        "discriminator step (with its log pi terms)": lambda: disc_step(fp32),
        "n-step window batch (3 x 256 rows)": lambda: windows(fp32),
        "AD-SAC step (with the rewards of 3 x 256 rows)": lambda: adsac_step(fp32),
        "whole update, float32": whole(fp32),
        "whole update, bf16 autocast": whole(bf16),
        "actor-loss step, eager float32": actor_step(actor_loss, False),
        "actor-loss step, torch.compile float32": actor_step(compiled, False),
        "actor-loss step, eager bf16": actor_step(actor_loss, True),
        "actor-loss step, torch.compile bf16": actor_step(compiled, True),
        "twin critics forward + backward, two MLPs (idrl)": twin_step,
        "twin critics forward + backward, one batched network (baddbmm)": batched_twin_step,
    }
    for fn in cases.values():  # warm up
        for _ in range(3):
            fn()
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            t = time.perf_counter()
            for _ in range(args.n):
                fn()
            times[name].append((time.perf_counter() - t) / args.n)
    rows = [{"part": name, "ms_per_call": 1000 * statistics.median(ts)} for name, ts in times.items()]
    result = {**bench_record("idrl-update", commit, 1), "n": args.n, "repeats": args.repeats,
              "torch_compile_warmup_s": compile_s, "rows": rows}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("One IDRL update, part by part", result),
        "Compare rows, not runs: the rows were timed interleaved, under the same load.",
        f"Hopper-v4, delay 5, batch 256, 256-256 networks; median of {args.repeats} interleaved blocks of {args.n} calls.",
        f"torch.compile's first calls (both precisions, 3 each) took {compile_s:.1f} s.", "",
        "| part | ms per call |", "|---|---:|",
    ]  # fmt: skip
    lines += [f"| {r['part']} | {r['ms_per_call']:.2f} |" for r in rows]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
