"""How much matrix-product work one update does: IDRL, its relatives and idrl's plain SAC.

Counts, with torch's FlopCounterMode, the floating-point operations of the matrix products
(forward and backward, the gradient penalty's double backward included) in one update, averaged
over `--updates` consecutive updates (the actor steps come every second update, and AD-SAC's coin
picks which actor), on Hopper-v4 with delay 5 and batch 256. The counts depend only on the network
and batch sizes, not on the machine. Beside them, the machine's rate for the update's commonest
product (256 x 256 by 256 x 256) in float32 and bfloat16, one thread, median of timed blocks: the
counts divided by that rate bound the time an update's products alone can take.

    python bench/update_flops.py --out results/bench-update-flops.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from hopper_setup import DELAY, hopper_agent, random_hopper_dataset
from torch.utils.flop_counter import FlopCounterMode, _FlopCounterMode

from idrl.envs import task_spaces
from idrl.provenance import bench_header, bench_record, git_commit
from idrl.train.sac import SAC, SACConfig

BATCH = 256


class FlopCounter(FlopCounterMode):
    """torch's FlopCounterMode without its module tracker, whose hooks refuse the autograd.grad of
    the discriminator's gradient penalty; the totals are the same."""

    def __enter__(self) -> FlopCounter:
        self.flop_counts.clear()
        self.mode = _FlopCounterMode(self)
        self.mode.__enter__()
        return self

    def __exit__(self, *args: object) -> None:
        self.mode.__exit__(*args)
        self.mode = None


def counted(update: Callable[[int], object], updates: int) -> float:
    """Mean matrix-product FLOPs of `update(step)` over steps 1..updates."""
    with FlopCounter(display=False) as mode:
        for step in range(1, updates + 1):
            update(step)
    return mode.get_total_flops() / updates


def sac_update(rng: np.random.Generator) -> Callable[[int], object]:
    """idrl's SAC core (the teacher's) on the delay-free Hopper-v4 state, a fixed random batch."""
    obs_space, act_space = task_spaces("Hopper-v4")
    sac = SAC(obs_space.shape[0], act_space.shape[0], act_space.low, act_space.high, SACConfig())
    obs_dim, act_dim = obs_space.shape[0], act_space.shape[0]
    batch = {
        "obs": torch.randn(BATCH, obs_dim),
        "action": torch.rand(BATCH, act_dim) * 2 - 1,
        "reward": torch.randn(BATCH),
        "next_obs": torch.randn(BATCH, obs_dim),
        "done": torch.zeros(BATCH),
        "discount": torch.full((BATCH,), 0.99),
    }
    return lambda step: sac.update(batch, step)


def product_rate(dtype: torch.dtype, n: int, repeats: int) -> float:
    """GFLOP/s of a 256 x 256 by 256 x 256 product in `dtype`."""
    a, b = torch.randn(BATCH, 256, dtype=dtype), torch.randn(256, 256, dtype=dtype)
    for _ in range(20):
        a @ b
    blocks = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            a @ b
        blocks.append((time.perf_counter() - t) / n)
    return 2 * BATCH * 256 * 256 / statistics.median(blocks) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench-update-flops.json"))
    parser.add_argument("--updates", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    commit = git_commit()
    rng = np.random.default_rng(0)
    path = random_hopper_dataset()
    programs = {"idrl SAC (the teacher's update, delay-free state)": sac_update(rng)}
    for algo in ("idrl", "idrl-noaux", "dac"):
        agent = hopper_agent(path, rng, algo)
        programs[f"idrl train --algo {algo} (discriminator + policy step)"] = lambda step, agent=agent: (
            agent.update(step, rng)
        )
    rows = [{"update": name, "gflop": counted(fn, args.updates) / 1e9} for name, fn in programs.items()]
    sac_gflop = rows[0]["gflop"]
    for row in rows:
        row["times_sac"] = row["gflop"] / sac_gflop
    rates = {str(d).removeprefix("torch."): product_rate(d, 200, 7) for d in (torch.float32, torch.bfloat16)}
    result = {**bench_record("update-flops", commit, 1), "updates": args.updates, "batch": BATCH,
              "delay": DELAY, "rows": rows, "product_gflop_per_s": rates}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Matrix-product work of one update", result),
        f"Hopper-v4, delay {DELAY}, batch {BATCH}, 256-256 networks; FLOPs of matrix products (forward and "
        f"backward) per update, mean of {args.updates} consecutive updates (torch FlopCounterMode).",
        "",
        "| update | GFLOP per update | x idrl SAC | ms at the float32 product rate | ms at the bfloat16 rate |",
        "|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['update']} | {r['gflop']:.3f} | {r['times_sac']:.2f} | {1e3 * r['gflop'] / rates['float32']:.2f} "
        f"| {1e3 * r['gflop'] / rates['bfloat16']:.2f} |"
        for r in rows
    ]
    lines += [
        "",
        f"Rate of a 256 x 256 by 256 x 256 product, one thread: {rates['float32']:.0f} GFLOP/s in float32, "
        f"{rates['bfloat16']:.0f} GFLOP/s in bfloat16 (median of 7 blocks of 200; load-sensitive, "
        "unlike the counts).",
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
