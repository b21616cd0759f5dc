"""Loader benchmark: idrl's flat loader and sampler against the plain Minari way, in one run.

A 1,000-episode x 1,000-step dataset with Hopper's sizes (11-dim observation, 3-dim action) under
delay 25 is written once with idrl's writer (synthetic states: the sizes decide the cost, not the
physics). Each method then runs in a fresh subprocess, so that its peak memory is its own:

* ``idrl``: `load_dataset` then `AugmentedSampler(...).sample(256)` (float32 tensors);
* ``plain``: `minari.load_dataset(...).iterate_episodes()`, x_t built per step in Python, all
  (x_t, x_{t+1}) pairs stacked, batches drawn from those arrays.

Reported: load time (for the sampler: load plus building it), 256-transition augmented batches per
second on one torch thread, and peak resident memory above the process's baseline, beside the size
of the raw arrays. Goals (issue 2): load < 2 s, >= 5,000 batches/s, peak < 2x the raw arrays.

    python bench/loader.py --out results/bench-loader.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

EPISODES, STEPS, OBS_DIM, ACT_DIM, DELAY, BATCH = 1000, 1000, 11, 3, 25, 256
DATASET_ID = "bench/hopper-sized-d25-v0"
SEED = 0


def build(root: Path) -> None:
    """Write the synthetic dataset with idrl's writer (Hopper-v4's spaces, delayed observations)."""
    from idrl.data.writer import write_dataset
    from idrl.delay import PreActions, observed_index
    from idrl.rollout import Episode

    rng = np.random.default_rng(SEED)

    def episodes() -> Iterator[Episode]:
        t = np.arange(STEPS + 1)
        for i in range(EPISODES):
            states = rng.normal(size=(STEPS + 1, OBS_DIM))
            yield Episode(
                seed=i,
                observations=states[observed_index(t, DELAY)],
                actions=rng.uniform(-1, 1, size=(STEPS, ACT_DIM)).astype(np.float32),
                rewards=rng.normal(size=STEPS),
                terminations=np.zeros(STEPS, dtype=bool),
                truncations=np.arange(STEPS) == STEPS - 1,
                states=states,
                pre_actions=np.zeros((DELAY, ACT_DIM), dtype=np.float32),
            )

    write_dataset(
        episodes(),
        DATASET_ID,
        env_id="Hopper-v4",
        delay=DELAY,
        pre_actions=PreActions.ZEROS,
        policy_name="synthetic",
        checkpoint_hash=None,
        seed=SEED,
        root=root,
    )


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(method: str, root: Path, iters: int) -> dict:
    """Run in a fresh process: load, then time batches; memory relative to after the imports."""
    import minari
    import torch

    from idrl.data.loader import load_dataset
    from idrl.data.samplers import AugmentedSampler
    from idrl.delay import augment

    torch.set_num_threads(1)
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    base = _rss_mb()
    start = time.perf_counter()
    if method == "idrl":
        data = load_dataset(DATASET_ID)
        loaded = time.perf_counter() - start
        sampler = AugmentedSampler(data, seed=SEED)
        ready = time.perf_counter() - start

        def batch() -> object:
            return sampler.sample(BATCH)
    else:
        xs, next_xs = [], []
        for ep in minari.load_dataset(DATASET_ID).iterate_episodes():
            pre = np.zeros((DELAY, ACT_DIM), dtype=np.float32)
            ext = list(pre) + list(ep.actions)
            seq = [
                augment(ep.observations[t], np.stack(ext[t : t + DELAY])) for t in range(len(ep.actions) + 1)
            ]
            xs.extend(seq[:-1])
            next_xs.extend(seq[1:])
        x, next_x = np.stack(xs).astype(np.float32), np.stack(next_xs).astype(np.float32)
        del xs, next_xs
        loaded = ready = time.perf_counter() - start
        rng = np.random.default_rng(SEED)

        def batch() -> object:
            idx = rng.integers(0, len(x), size=BATCH)
            return torch.from_numpy(x[idx]), torch.from_numpy(next_x[idx])

    for _ in range(50):
        batch()
    start = time.perf_counter()
    for _ in range(iters):
        batch()
    elapsed = time.perf_counter() - start
    return {
        "method": method,
        "load_s": loaded,
        "ready_s": ready,
        "batches_per_s": iters / elapsed,
        "batch_iters": iters,
        "peak_mb_above_baseline": _peak_mb() - base,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench-loader.json"))
    parser.add_argument("--iters", type=int, default=5000)
    parser.add_argument("--measure", choices=["idrl", "plain"], help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--render", type=Path, help="rebuild the Markdown summary of an existing result file")
    args = parser.parse_args()
    if args.render:
        args.render.with_suffix(".md").write_text(render(json.loads(args.render.read_text())))
        return
    if args.measure:
        print(json.dumps(measure(args.measure, args.root, args.iters)))
        return

    from idrl.provenance import bench_record, git_commit

    commit = git_commit()  # the code that runs is the code of now
    with tempfile.TemporaryDirectory(prefix="idrl-bench-") as tmp:
        root = Path(tmp)
        start = time.perf_counter()
        build(root)
        write_s = time.perf_counter() - start
        runs = []
        for method in ("idrl", "plain"):
            cmd = [
                sys.executable,
                __file__,
                "--measure",
                method,
                "--root",
                str(root),
                "--iters",
                str(args.iters),
            ]
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            runs.append(json.loads(out.strip().splitlines()[-1]))
            print(runs[-1], flush=True)
    raw_mb = ((EPISODES * (STEPS + 1)) * OBS_DIM * 8 + EPISODES * STEPS * (ACT_DIM * 4 + 8 + 2)) / 2**20
    by = {r["method"]: r for r in runs}
    result = {
        **bench_record("loader", commit, 1),
        "seed": SEED,
        "dataset": {
            "episodes": EPISODES,
            "steps_per_episode": STEPS,
            "obs_dim": OBS_DIM,
            "act_dim": ACT_DIM,
            "delay": DELAY,
            "batch": BATCH,
            "write_s": write_s,
            "raw_arrays_mb": raw_mb,
        },
        "runs": runs,
        "goals": {
            "load_under_2s": by["idrl"]["ready_s"] < 2.0,
            "at_least_5000_batches_per_s": by["idrl"]["batches_per_s"] >= 5000,
            "peak_under_2x_raw": by["idrl"]["peak_mb_above_baseline"] < 2 * raw_mb,
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    args.out.with_suffix(".md").write_text(render(result))
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")


def render(result: dict) -> str:
    """The Markdown summary of a result file (``--render FILE`` rebuilds it without rerunning)."""
    from idrl.provenance import bench_header

    d = result["dataset"]
    lines = [
        *bench_header("Loader benchmark", result),
        f"Dataset: {d['episodes']} episodes x {d['steps_per_episode']} steps, observation {d['obs_dim']}, "
        f"action {d['act_dim']}, delay {d['delay']}; raw arrays {d['raw_arrays_mb']:.1f} MiB; seed {result['seed']}.",
        "",
        "| method | load (s) | load + sampler ready (s) | batches of 256 / s | peak memory above baseline (MiB) |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in result["runs"]:
        lines.append(
            f"| {r['method']} | {r['load_s']:.2f} | {r['ready_s']:.2f} | {r['batches_per_s']:.0f} | "
            f"{r['peak_mb_above_baseline']:.0f} |"
        )
    lines += [
        "",
        "Goals (issue 2): "
        + ", ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in result["goals"].items()),
    ]
    lines += ["", f"Software: {json.dumps(result['software'])}", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
