"""What the update benchmarks share: a small random-policy Hopper-v4 dataset under delay 5 and an
agent of `idrl train` on it, its replay filled with random rows (the data do not change the cost)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from idrl.data.collect import CollectConfig, collect
from idrl.data.loader import choose_episodes, load_dataset
from idrl.train.adsac import ADSACConfig
from idrl.train.idrl_trainer import ALGOS, IDRLAgent, IDRLConfig, make_agent

DELAY = 5


def random_hopper_dataset() -> Path:
    """20 random-policy Hopper-v4 episodes under delay 5, in a fresh temporary Minari root."""
    os.environ["MINARI_DATASETS_PATH"] = tempfile.mkdtemp(prefix="idrl-bench-")
    config = CollectConfig(env_id="Hopper-v4", delay=DELAY, n_episodes=20, policy="random")
    return collect(config, progress=False)


def hopper_agent(path: Path, rng: np.random.Generator, algo: str = "idrl", bf16: bool = False) -> IDRLAgent:
    """An agent of `algo` on the dataset at `path`, learning from the first step, with 5,000 random
    replay rows (episodes of 500)."""
    adsac = ADSACConfig(learning_starts=0, auxiliary=ALGOS[algo].auxiliary)  # as train_idrl sets it
    config = IDRLConfig(dataset=str(path), algo=algo, adsac=adsac, bf16=bf16)
    data = load_dataset(path)
    agent = make_agent(config, data, choose_episodes(data.num_episodes, None, 0), torch.device("cpu"))
    x_dim, tau_dim, act_dim = agent.spec.obs_dim, agent.replay.arrays["x_tau"].shape[1], agent.spec.act_dim
    for i in range(5000):
        agent.replay.add(x=rng.standard_normal(x_dim), x_tau=rng.standard_normal(tau_dim),
                         action=rng.uniform(-1, 1, act_dim), next_x=rng.standard_normal(x_dim),
                         next_x_tau=rng.standard_normal(tau_dim), end=i % 500 == 499)  # fmt: skip
    return agent
