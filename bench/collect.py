"""Collection benchmark: `idrl collect` on Hopper-v4 (delay 5), in-process and with worker processes,
beside the bare environment stepped with random actions, all in one run.

The acting policy is the shipped Hopper-v4 D=5 expert if there is one, otherwise an untrained actor
of the same architecture (same inference cost; its episodes are short, so resets weigh more and
the rate is conservative). The result file says which. Projected time for 1,000 trajectories of
1,000 steps = 10^6 / rate (issue 3's goal: under 10 minutes).

    python bench/collect.py --out results/bench-collect.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

ENV, DELAY, SEED = "Hopper-v4", 5, 0


def bare_env_rate(steps: int) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(ENV)
    rng = np.random.default_rng(SEED)
    env.reset(seed=SEED)
    low, high = env.action_space.low, env.action_space.high
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(low, high))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def policy_path(tmp: Path) -> tuple[str, str]:
    from idrl.errors import IdrlError
    from idrl.experts.zoo import find_expert

    try:
        return str(find_expert(ENV, DELAY).path), "shipped expert"
    except IdrlError:
        import torch

        from idrl.experts.teacher import actor_spec
        from idrl.policy import ActorPolicy, save_policy

        torch.manual_seed(SEED)
        spec = actor_spec(
            "untrained", ENV, DELAY, "augmented", 11 + 3 * DELAY, 3, (256, 256), -np.ones(3), np.ones(3)
        )
        return str(
            save_policy(ActorPolicy.build(spec), tmp / "policy")
        ), "untrained actor, expert architecture"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench-collect.json"))
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()

    import torch

    from idrl.data.collect import CollectConfig, collect
    from idrl.data.loader import load_dataset
    from idrl.provenance import bench_header, bench_record, git_commit

    torch.set_num_threads(1)
    runs = []
    commit = git_commit()  # the code that runs is the code of now
    with tempfile.TemporaryDirectory(prefix="idrl-bench-collect-") as tmp:
        policy, kind = policy_path(Path(tmp))
        runs.append(
            {"method": "bare env, random actions", "steps_per_s": bare_env_rate(20_000), "processes": 1}
        )
        for num_envs, processes in ((1, False), (10, False), (2, True)):
            config = CollectConfig(
                env_id=ENV, delay=DELAY, n_episodes=args.episodes, policy=policy, seed=SEED, num_envs=num_envs,
                processes=processes, dataset_id=f"bench/c{num_envs}{int(processes)}-v0", out=tmp,
            )  # fmt: skip
            start = time.perf_counter()
            path = collect(config, progress=False)
            elapsed = time.perf_counter() - start
            steps = load_dataset(path).num_steps
            runs.append({
                "method": f"idrl collect, {num_envs} env(s)" + (", each in a worker process" if processes else ", in-process"),
                "num_envs": num_envs, "processes": num_envs + 1 if processes else 1, "episodes": args.episodes,
                "steps": steps, "seconds": elapsed, "steps_per_s": steps / elapsed,
                "projected_min_for_1000x1000": 1e6 / (steps / elapsed) / 60,
            })  # fmt: skip
            print(runs[-1], flush=True)
    result = {
        **bench_record("collect", commit, 1),
        "seed": SEED,
        "env_id": ENV,
        "delay": DELAY,
        "policy": kind,
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Collection benchmark", result),
        f"Policy: {kind}; {ENV}, delay {DELAY}.", "",
        "| method | processes | steps/s | projected minutes for 1,000 x 1,000 steps |", "|---|---:|---:|---:|",
    ]  # fmt: skip
    for r in runs:
        proj = r.get("projected_min_for_1000x1000")
        lines.append(
            f"| {r['method']} | {r['processes']} | {r['steps_per_s']:.0f} | {'-' if proj is None else f'{proj:.1f}'} |"
        )
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
