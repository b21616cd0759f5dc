"""Training speed: `idrl train` (IDRL) and idrl's plain SAC teacher on Hopper-v4, beside
Stable-Baselines3's SAC on Hopper-v4, measured in one run with the same torch thread count.

SB3 lives only in the benchmark's own environment (``--sb3-python``, made by ``make bench-train``),
never as a dependency of idrl. Each program runs `--warmup` random-action steps (learning starts
there), then `--steps` learning steps; the rate counted is environment steps per second over the
learning steps only (one gradient update per environment step in all three), evaluation excluded.
IDRL trains on a small random-policy Hopper-v4 dataset under delay 5 (the data do not change the
cost of an update).

    python bench/train_speed.py --sb3-python bench/.venv-sb3/bin/python --out results/bench-train-speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

SB3_CHILD = """
import json, sys, time, warnings
import torch
torch.set_num_threads({threads})
warnings.simplefilter("ignore")
import gymnasium as gym
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

class Clock(BaseCallback):
    def __init__(self):
        super().__init__()
        self.t0 = None
    def _on_step(self):
        if self.num_timesteps == {warmup}:
            self.t0 = time.perf_counter()
        return True

env = gym.make("Hopper-v4")
model = SAC("MlpPolicy", env, learning_starts={warmup}, batch_size=256, policy_kwargs=dict(net_arch=[256, 256]),
            seed=0, device="cpu", verbose=0)
clock = Clock()
model.learn(total_timesteps={warmup} + {steps}, callback=clock)
elapsed = time.perf_counter() - clock.t0
import stable_baselines3
print(json.dumps({{"steps_per_s": {steps} / elapsed, "sb3": stable_baselines3.__version__, "torch": torch.__version__}}))
"""


def learning_rate(metrics: Path, warmup: int) -> float:
    """Steps per second over the learning phase, from the run's logged rate rows."""
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    rates = [r["perf/steps_per_s"] for r in rows if "perf/steps_per_s" in r and r["step"] > warmup + 1000]
    return sum(rates) / len(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--sb3-python", required=True, help="the Python of the benchmark's own SB3 environment"
    )
    parser.add_argument("--out", type=Path, default=Path("results/bench-train-speed.json"))
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()

    import torch

    from idrl.data.collect import CollectConfig, collect
    from idrl.experts.teacher import TeacherConfig, train_teacher
    from idrl.provenance import bench_header, bench_record, git_commit
    from idrl.train.adsac import ADSACConfig
    from idrl.train.idrl_trainer import IDRLConfig, train_idrl
    from idrl.train.sac import SACConfig

    torch.set_num_threads(args.threads)
    total = args.warmup + args.steps
    commit = git_commit()  # the code that runs is the code of now
    runs = []
    child = SB3_CHILD.format(threads=args.threads, warmup=args.warmup, steps=args.steps)
    out = subprocess.run([args.sb3_python, "-c", child], check=True, capture_output=True, text=True).stdout
    sb3 = json.loads(out.strip().splitlines()[-1])
    runs.append({"program": f"Stable-Baselines3 {sb3['sb3']} SAC", "steps_per_s": sb3["steps_per_s"]})
    print(runs[-1], flush=True)
    with tempfile.TemporaryDirectory(prefix="idrl-bench-train-") as tmp:
        tmp_path = Path(tmp)
        cfg = TeacherConfig(env_id="Hopper-v4", steps=total, eval_every=total, eval_episodes=1,
                            sac=SACConfig(learning_starts=args.warmup), threads=args.threads)  # fmt: skip
        train_teacher(cfg, tmp_path / "sac", progress=False)
        runs.append(
            {
                "program": "idrl SAC (teacher)",
                "steps_per_s": learning_rate(tmp_path / "sac" / "metrics.jsonl", args.warmup),
            }
        )
        print(runs[-1], flush=True)
        os.environ["MINARI_DATASETS_PATH"] = str(tmp_path / "data")
        path = collect(
            CollectConfig(env_id="Hopper-v4", delay=5, n_episodes=20, policy="random"), progress=False
        )
        for bf16 in (False, True):
            cfg = IDRLConfig(dataset=str(path), steps=total, eval_every=total, eval_episodes=1, threads=args.threads,
                             bf16=bf16, adsac=ADSACConfig(learning_starts=args.warmup))  # fmt: skip
            start = time.perf_counter()
            folder = tmp_path / f"idrl-bf16-{bf16}"
            train_idrl(cfg, folder, progress=False)
            runs.append({
                "program": f"idrl train (IDRL: discriminator + AD-SAC, {'bfloat16 autocast' if bf16 else 'float32'})",
                "steps_per_s": learning_rate(folder / "metrics.jsonl", args.warmup),
                "wall_s_incl_warmup": time.perf_counter() - start,
            })  # fmt: skip
            print(runs[-1], flush=True)
    result = {
        **bench_record("train-speed", commit, args.threads),
        "warmup_steps": args.warmup,
        "learning_steps": args.steps,
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        *bench_header("Training speed", result),
        f"Hopper-v4 (IDRL: delay 5); {args.warmup} warm-up steps, then {args.steps} learning steps, one update each.", "",
        "| program | environment steps / s while learning |", "|---|---:|",
    ]  # fmt: skip
    lines += [f"| {r['program']} | {r['steps_per_s']:.1f} |" for r in runs]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
