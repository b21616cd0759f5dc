"""Shared fixtures: every test writes datasets into its own temporary Minari root."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest
import torch

torch.set_num_threads(1)

IP = "InvertedPendulum-v4"  # short random episodes (3-20 steps), true terminations
PENDULUM = "Pendulum-v1"  # 200-step episodes ending by time limit only


@pytest.fixture(autouse=True)
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def action_space(env_id: str) -> gym.spaces.Box:
    from idrl.envs import make_env

    return make_env(env_id, 0).action_space
