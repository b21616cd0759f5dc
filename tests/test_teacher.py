"""The SAC teacher: it learns on an easy task, and a resumed run equals an uninterrupted one."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_same_policy

from idrl.errors import IdrlError
from idrl.experts.teacher import TeacherConfig, train_teacher
from idrl.train.replay import ReplayBuffer
from idrl.train.sac import SACConfig

TINY = SACConfig(hidden=(32, 32), learning_starts=100, batch_size=32, buffer_size=5000)


def tiny(steps: int) -> TeacherConfig:
    return TeacherConfig(
        env_id="Pendulum-v1", steps=steps, eval_every=200, eval_episodes=2, checkpoint_every=100, sac=TINY
    )


def test_n_step_returns_stop_at_episode_ends() -> None:
    buf = ReplayBuffer(100, 1, 1, n_step=3, gamma=0.5)
    obs = [np.array([float(i)]) for i in range(6)]
    for i in range(4):
        buf.add(obs[i], np.zeros(1), 1.0, obs[i + 1], terminated=i == 3, truncated=False)
    # rows: t=0 (3 steps), then the episode ends at t=3: t=1 (3 steps), t=2 (2 steps), t=3 (1 step)
    np.testing.assert_allclose(buf.rewards[:4], [1.75, 1.75, 1.5, 1.0])
    np.testing.assert_allclose(buf.discounts[:4], [0.125, 0.125, 0.25, 0.5])
    np.testing.assert_array_equal(buf.dones[:4], [0, 1, 1, 1])
    np.testing.assert_array_equal(buf.next_obs[:4, 0], [3, 4, 4, 4])
    buf.add(obs[0], np.zeros(1), 1.0, obs[1], terminated=False, truncated=True)
    assert buf.dones[4] == 0 and buf.discounts[4] == 0.5  # a time limit bootstraps


def test_resume_repeats_the_run_exactly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    straight = train_teacher(tiny(600), tmp_path / "straight", progress=False)
    train_teacher(tiny(300), tmp_path / "resumed", progress=False)
    resumed = train_teacher(tiny(600), tmp_path / "resumed", resume=True, progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "resumed" / "policy")
    assert straight["final_validation_return"] == resumed["final_validation_return"]
    rows = [json.loads(line) for line in (tmp_path / "resumed" / "metrics.jsonl").read_text().splitlines()]
    steps = [r["step"] for r in rows if "train/episode_return" in r]
    assert steps == sorted(steps) and len(steps) == len(set(steps))  # no duplicated rows after resume


def test_refuses_to_overwrite_or_resume_nothing(tmp_path: Path) -> None:
    with pytest.raises(IdrlError, match="nothing to resume"):
        train_teacher(tiny(200), tmp_path / "none", resume=True, progress=False)
    train_teacher(tiny(200), tmp_path / "run", progress=False)
    with pytest.raises(IdrlError, match="already holds a run"):
        train_teacher(tiny(200), tmp_path / "run", progress=False)


def test_learns_pendulum(tmp_path: Path) -> None:
    """A few thousand steps lift Pendulum far above a random policy (about -1200)."""
    cfg = TeacherConfig(
        env_id="Pendulum-v1",
        steps=4000,
        eval_every=4000,
        eval_episodes=3,
        checkpoint_every=10_000,
        sac=SACConfig(hidden=(64, 64), learning_starts=500),
    )
    result = train_teacher(cfg, tmp_path / "learn", progress=False)
    assert result["final_validation_return"] > -600


def test_expert_report_lists_runs_under_way_with_their_resume_command(tmp_path: Path) -> None:
    from idrl.experts.zoo import report

    run = tmp_path / "runs" / "pendulum-v1" / "teacher-s0"
    train_teacher(tiny(300), run, progress=False)
    (run / "result.json").unlink()  # as if stopped at its last checkpoint
    text = report(runs=tmp_path / "runs").split("## Under way")[1]
    command = f"idrl expert teacher --env Pendulum-v1 --seed 0 --eval-every 200 --steps 300 --out {run} --resume --ship"
    assert "| Pendulum-v1 | teacher | 300 | 300 | " in text and f"| stopped | `{command}` |" in text


def test_teacher_ship_flag_ships_and_files_the_finished_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from idrl_cli.main import main

    from idrl.experts import zoo

    monkeypatch.chdir(tmp_path)  # results/experts, where runs are filed, is relative
    monkeypatch.setattr(zoo, "TEACHERS", tmp_path / "teachers")
    monkeypatch.setattr(zoo, "REPORT_EPISODES", 2)
    args = [
        "expert",
        "teacher",
        "--env",
        "Pendulum-v1",
        "--steps",
        "300",
        "--out",
        "run",
        "--quiet",
        "--ship",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert (
        "shipped the Pendulum-v1 teacher" in out
        and (tmp_path / "teachers" / "pendulum-v1-s0" / "card.json").exists()
    )
    assert (tmp_path / "results" / "experts" / tmp_path.name / "run" / "metrics.jsonl").exists()


def test_state_noise_reaches_the_actor_only_and_resumes_exactly(tmp_path: Path) -> None:
    """With state noise the actor's inputs are the batch's states plus noise of about that many
    state stds; the critics' stay the true states; a resumed run equals an uninterrupted one."""
    from idrl.experts import teacher as teacher_module
    from idrl.policy import PolicySpec
    from idrl.train.sac import SAC

    seen: list[dict] = []
    replay = ReplayBuffer(1000, 3, 1, 1, 0.99)
    rng = np.random.default_rng(0)
    for _ in range(500):
        replay.add(
            rng.normal(0, [1, 10, 100], 3), np.zeros(1), 0.0, rng.normal(0, [1, 10, 100], 3), False, False
        )
    sac = SAC(3, 1, np.array([-1.0]), np.array([1.0]), replace(TINY, batch_size=400))
    sac.update = lambda batch, step: seen.append(batch) or {}  # type: ignore[method-assign]
    spec = PolicySpec("t", "Pendulum-v1", 0, "zeros", "delayed", 3, 1, (32, 32), (-1.0,), (1.0,))
    agent = teacher_module.SACAgent(sac, replay, spec, state_noise=0.5)
    agent.update(sac.config.learning_starts, rng)
    batch = seen[0]
    for key in ("obs", "next_obs"):
        ratio = (batch[f"actor_{key}"] - batch[key]).std(0) / batch["obs"].std(0)
        np.testing.assert_allclose(ratio.numpy(), 0.5, rtol=0.15)
    assert agent.state_dict()["state_std"].shape == (3,)

    noisy = replace(tiny(600), state_noise=0.3)
    assert noisy.run_name == "teacher-noise0.3-s0" and tiny(600).run_name == "teacher-s0"
    straight = train_teacher(noisy, tmp_path / "straight", progress=False)
    train_teacher(replace(noisy, steps=300), tmp_path / "resumed", progress=False)
    resumed = train_teacher(noisy, tmp_path / "resumed", resume=True, progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "resumed" / "policy")
    assert straight["final_validation_return"] == resumed["final_validation_return"]
    clean = train_teacher(tiny(600), tmp_path / "clean", progress=False)
    assert clean["final_validation_return"] != straight["final_validation_return"]
