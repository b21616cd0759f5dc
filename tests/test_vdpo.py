"""VDPO: the delayed policy moves to the teacher's action distribution; ship and collect with it."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_same_policy

from idrl.data.collect import CollectConfig, collect
from idrl.data.loader import load_dataset
from idrl.delay import ObservationDelay
from idrl.errors import IdrlError
from idrl.experts import vdpo as vdpo_module
from idrl.experts import zoo
from idrl.experts.paper import stop_at_target
from idrl.experts.teacher import TeacherConfig, actor_spec
from idrl.experts.vdpo import VDPOConfig, gaussian_kl, train_expert, train_vdpo
from idrl.nets import BeliefActor, DirectBelief, RolloutBelief, TransformerBelief
from idrl.policy import ActorPolicy, load_policy, save_policy
from idrl.train import loop as loop_module


@pytest.fixture
def teacher(tmp_path: Path) -> Path:
    """A fixed random SAC-shaped actor on Pendulum's true state stands in for a trained teacher."""
    torch.manual_seed(0)
    spec = actor_spec(
        "sac-teacher", "Pendulum-v1", 0, "delayed", 3, 1, (32, 32), np.array([-2.0]), np.array([2.0])
    )
    folder = save_policy(ActorPolicy.build(spec), tmp_path / "teacher" / "best")
    (folder.parent / "config.json").write_text(json.dumps({"env_id": "Pendulum-v1", "seed": 0}))
    (folder.parent / "result.json").write_text(json.dumps({"best_validation_return": 0.0, "steps": 10}))
    return folder


def tiny(teacher: Path, steps: int, delay: int = 2, belief: str = "head") -> VDPOConfig:
    return VDPOConfig(
        env_id="Pendulum-v1", delay=delay, teacher=str(teacher), steps=steps, hidden=(64, 64),
        update_every=200, updates=100, eval_every=400, eval_episodes=2, checkpoint_every=200,
        belief=belief, belief_hidden=(32, 32),
    )  # fmt: skip


def metric(run: Path, name: str) -> list[float]:
    rows = [json.loads(r) for r in (run / "metrics.jsonl").read_text().splitlines()]
    return [r[name] for r in rows if name in r]


def test_kl_closed_form() -> None:
    m, s = torch.tensor([[0.3, -1.0]]), torch.tensor([[0.1, -0.5]])
    p, q = torch.distributions.Normal(m, s.exp()), torch.distributions.Normal(m * 2, (s * 0.5).exp())
    expected = torch.distributions.kl_divergence(p, q).sum(-1)
    torch.testing.assert_close(gaussian_kl(m, s, m * 2, s * 0.5), expected)


def test_distillation_brings_the_student_to_the_teacher(teacher: Path, tmp_path: Path) -> None:
    train_vdpo(tiny(teacher, 1200), tmp_path / "run", progress=False)
    kls = [
        json.loads(r)["train/kl"]
        for r in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
        if "kl" in r
    ]
    assert kls[-1] < kls[0] / 3
    student = load_policy(tmp_path / "run" / "policy")
    assert (
        student.spec.observation == "augmented" and student.spec.delay == 2 and student.spec.obs_dim == 3 + 2
    )


@pytest.mark.parametrize("belief", ["rollout", "direct", "transformer"])
def test_an_own_belief_learns_the_dynamics_and_ships_inside_the_policy(
    teacher: Path, tmp_path: Path, belief: str
) -> None:
    train_vdpo(tiny(teacher, 1200, delay=3, belief=belief), tmp_path / "run", progress=False)
    kls, mses = metric(tmp_path / "run", "train/kl"), metric(tmp_path / "run", "train/belief_mse")
    assert kls[-1] < kls[0] / 3 and mses[-1] < mses[0] / 3
    student = load_policy(tmp_path / "run" / "policy")
    assert isinstance(student.actor, BeliefActor) and student.spec.belief == belief
    # the exported belief predicts Pendulum's s_t from x_t far better than "nothing moved" does
    env = ObservationDelay(gym.make("Pendulum-v1"), delay=3, observation="augmented")
    x, info = env.reset(seed=5)
    xs, states = [], []
    for _ in range(60):
        x, *_, info = env.step(student.act(x[None])[0])
        xs.append(x)
        states.append(info["state"])
    x, s = torch.as_tensor(np.array(xs)), torch.as_tensor(np.array(states))
    with torch.no_grad():
        predicted = student.actor.belief.predict(x)[:, -1]
    assert ((predicted - s) ** 2).mean() < ((x[:, :3] - s) ** 2).mean() / 2


def test_the_belief_horizon_trains_on_that_many_steps_of_the_rollout(teacher: Path, tmp_path: Path) -> None:
    torch.manual_seed(0)
    belief = RolloutBelief(state_dim=3, act_dim=1, delay=4, hidden=(16,))
    x, window = torch.randn(8, 3 + 4), torch.randn(8, 4 * 3)
    with torch.no_grad():
        errors = ((belief.predict(x) - window.view(8, 4, 3)) ** 2).mean((0, 2))  # the scales are 1 here
        for horizon in (1, 2, 4):
            torch.testing.assert_close(belief.loss(x, window, horizon), errors[:horizon].mean())
    with pytest.raises(IdrlError, match=r"--belief-horizon must lie in 1\.\.2"):
        train_vdpo(
            replace(tiny(teacher, 400, belief="rollout"), belief_horizon=3), tmp_path / "x", progress=False
        )
    for belief in ("head", "direct"):
        with pytest.raises(IdrlError, match="applies to the rollout belief only"):
            config = replace(tiny(teacher, 400, belief=belief), belief_horizon=2)
            train_vdpo(config, tmp_path / "x", progress=False)
    config = replace(tiny(teacher, 400, belief="rollout"), belief_horizon=2)
    assert "--belief rollout --belief-hidden 32,32 --belief-horizon 2" in zoo.train_command(
        json.loads(json.dumps(asdict(config)))
    )
    shutil.copytree(teacher.parent, tmp_path / "runs" / "pendulum-v1" / "teacher-s0")  # finished: not trained
    run_dir, _ = train_expert(TeacherConfig(env_id="Pendulum-v1"), config, tmp_path / "runs", progress=False)
    assert run_dir.name == "vdpo-rollout-h2-d2-s0"


def test_the_direct_belief_predicts_offsets_from_the_delayed_state_and_trains_on_the_window() -> None:
    torch.manual_seed(0)
    belief = DirectBelief(state_dim=3, act_dim=1, delay=4, hidden=(16,))
    x, window = torch.randn(64, 3 + 4), torch.randn(64, 4 * 3)
    belief.fit_scale(x, window)
    path = torch.cat([x[:, None, :3], window.view(64, 4, 3)], 1)
    torch.testing.assert_close(belief.offset_std, (path[:, 1:] - path[:, :1]).std(0))
    with torch.no_grad():
        predicted = belief.predict(x)
        assert predicted.shape == (64, 4, 3)
        error = (((predicted - window.view(64, 4, 3)) / belief.state_std) ** 2).mean()
        torch.testing.assert_close(belief.loss(x, window), error)  # every step of the window
        torch.testing.assert_close(belief.predict(x, 2), predicted[:, :2])
        torch.nn.init.zeros_(belief.net[-1].weight)
        torch.nn.init.zeros_(belief.net[-1].bias)
        assert torch.equal(belief.predict(x), x[:, None, :3].expand(64, 4, 3))  # no offset: s_{t-D}


def test_the_transformer_belief_is_causal_and_predicts_offsets_from_the_delayed_state(
    teacher: Path, tmp_path: Path
) -> None:
    torch.manual_seed(0)
    belief = TransformerBelief(state_dim=3, act_dim=1, delay=4, hidden=(16, 16))
    x = torch.randn(64, 3 + 4)
    belief.fit_scale(x, torch.randn(64, 4 * 3))
    with torch.no_grad():
        predicted = belief.predict(x)
        assert predicted.shape == (64, 4, 3) and belief.predict(x[0]).shape == (4, 3)
        torch.testing.assert_close(belief.predict(x[:1])[0], predicted[0])  # rows are independent
        later = x.clone()
        later[:, 3 + 2 :] += 1.0  # a_{t-D+2}, a_{t-D+3} changed: steps 1 and 2 cannot see them
        moved = belief.predict(later)
        assert torch.equal(moved[:, :2], predicted[:, :2]) and not torch.allclose(
            moved[:, 2:], predicted[:, 2:]
        )
        torch.nn.init.zeros_(belief.decoder.weight)
        torch.nn.init.zeros_(belief.decoder.bias)
        assert torch.equal(belief.predict(x), x[:, None, :3].expand(64, 4, 3))  # no offset: s_{t-D}
    with pytest.raises(IdrlError, match="one width per block"):
        config = replace(tiny(teacher, 400, belief="transformer"), belief_hidden=(32, 16))
        train_vdpo(config, tmp_path / "x", progress=False)
    line = zoo.train_command(json.loads(json.dumps(asdict(replace(config, belief_hidden=(16, 16, 16))))))
    assert "--belief transformer --belief-hidden 16,16,16" in line


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal of a device that is not there")
def test_a_missing_device_is_refused_before_anything_runs(teacher: Path, tmp_path: Path) -> None:
    with pytest.raises(IdrlError, match="no CUDA device"):
        train_vdpo(replace(tiny(teacher, 400), device="cuda"), tmp_path / "x", progress=False)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("belief", ["head", "rollout", "direct", "transformer"])
def test_resume_repeats_the_run_exactly(teacher: Path, tmp_path: Path, belief: str) -> None:
    train_vdpo(tiny(teacher, 800, belief=belief), tmp_path / "straight", progress=False)
    train_vdpo(tiny(teacher, 400, belief=belief), tmp_path / "resumed", progress=False)
    train_vdpo(tiny(teacher, 800, belief=belief), tmp_path / "resumed", resume=True, progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "resumed" / "policy")


def test_a_target_ends_the_run_at_the_first_evaluation_that_reaches_it(teacher: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    cfg = replace(tiny(teacher, 1200), stop_at=-1e9)  # every Pendulum return reaches it
    result = train_vdpo(cfg, run, progress=False)
    assert result["steps"] == 400 and result["reached_stop_at"] and len(metric(run, "eval/return")) == 1
    with pytest.raises(IdrlError, match="only --steps and --stop-at may change"):
        train_vdpo(replace(cfg, lr=1e-3), run, resume=True, progress=False)
    # resumed with a target no return reaches, it spends its budget, as a run without one does
    result = train_vdpo(replace(cfg, stop_at=1.0), run, resume=True, progress=False)
    assert result["steps"] == 1200 and not result["reached_stop_at"]
    train_vdpo(tiny(teacher, 1200), tmp_path / "straight", progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", run / "policy")
    assert "stop_at" not in json.loads((tmp_path / "straight" / "result.json").read_text())
    config = json.loads((run / "config.json").read_text())
    line = (
        "idrl expert train --env Pendulum-v1 --delay 2 --steps 1200 --seed 0 --belief-hidden 32,32 --eval-every 400 "
        "--stop-at 1.0"
    )
    assert zoo.train_command(config) == line
    # a teacher trained on a budget other than the task's is named, so that the line repeats it
    (teacher.parent / "config.json").write_text(json.dumps({"env_id": "Pendulum-v1", "seed": 0, "steps": 30}))
    assert zoo.train_command(config) == f"{line} --teacher-steps 30"
    (teacher.parent / "config.json").write_text(
        json.dumps({"env_id": "Pendulum-v1", "seed": 0, "state_noise": 0.4})
    )
    assert zoo.train_command(config) == f"{line} --teacher-noise 0.4"


def test_a_run_resumed_at_its_last_step_keeps_its_figures_and_one_short_of_it_is_refused(
    teacher: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    first = train_vdpo(tiny(teacher, 400), run, progress=False)
    again = train_vdpo(tiny(teacher, 400), run, resume=True, progress=False)
    assert again["steps"] == 400 and again["final_validation_return"] == first["final_validation_return"]
    assert len(metric(run, "eval/return")) == 1  # nothing was evaluated twice
    with pytest.raises(IdrlError, match="checkpoint is at step 400: resume with --steps 400 or more"):
        train_vdpo(tiny(teacher, 200), run, resume=True, progress=False)
    assert (run / "result.json").exists()  # a refused resume changes nothing

    def crash(*args: object, **kwargs: object) -> None:
        raise RuntimeError("crashed")

    # resumed to go further, the run is unfinished until it ends: no stale result describes best/
    monkeypatch.setattr(loop_module, "evaluate", crash)
    with pytest.raises(RuntimeError, match="crashed"):
        train_vdpo(tiny(teacher, 800), run, resume=True, progress=False)
    assert not (run / "result.json").exists()


def test_refuses_a_teacher_for_another_task(teacher: Path, tmp_path: Path) -> None:
    cfg = VDPOConfig(env_id="InvertedPendulum-v4", delay=2, teacher=str(teacher), steps=100)
    with pytest.raises(IdrlError, match="not a delay-free teacher for InvertedPendulum-v4"):
        train_vdpo(cfg, tmp_path / "x", progress=False)


def test_ship_then_collect_with_the_expert(
    teacher: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    train_vdpo(tiny(teacher, 400), tmp_path / "run", progress=False)
    monkeypatch.setattr(zoo, "ZOO", tmp_path / "zoo")
    monkeypatch.setattr(zoo, "REPORT_EPISODES", 3)
    entry = zoo.ship(tmp_path / "run", teacher.parent)
    card = json.loads((entry.path / "card.json").read_text())
    assert card["delay"] == 2 and card["evaluation"]["seed_set"] == zoo.REPORT_SEED and card["git_commit"]
    assert zoo.find_expert("Pendulum-v1", 2).path == entry.path
    with pytest.raises(IdrlError, match="shipped: Pendulum-v1 D=2"):
        zoo.find_expert("Pendulum-v1", 7)
    path = collect(CollectConfig(env_id="Pendulum-v1", delay=2, n_episodes=2), progress=False)
    data = load_dataset(path)
    assert path.name == "pendulum-v1-d2-expert-v0"
    assert data.meta.policy.name == "vdpo" and data.meta.policy_card["delay"] == 2
    assert data.meta.policy.checkpoint_hash == card["policy_sha256"]
    runs, filed = tmp_path / "runs", tmp_path / "filed"
    for delay, best in ((2, 1.0), (3, -812.5)):  # D=2 is shipped, D=3 is not
        run = runs / "pendulum-v1" / f"vdpo-rollout-d{delay}-s0"
        run.mkdir(parents=True)
        result = {"env_id": "Pendulum-v1", "delay": delay, "steps": 400, "seed": 0,
                  "best_validation_return": best, "final_validation_return": best - 1}  # fmt: skip
        (run / "result.json").write_text(json.dumps(result))
        (run / "config.json").write_text(json.dumps({"belief": "rollout"}))
        assert zoo.file_run(run, filed) == filed / "pendulum-v1" / run.name
    text = zoo.report(runs=runs, filed=filed)
    assert f"| Pendulum-v1 | 2 | {card['evaluation']['return_mean']:.2f} +- " in text
    assert f"| {card['vdpo']['result']['best_validation_return']:.2f} / - |" in text  # no --stop-at
    assert (
        "## Trained, not shipped" in text
        and "| Pendulum-v1 | 3 | rollout | 400 | 0 | -812.50 | -813.50 | - |" in text
    )
    assert "| Pendulum-v1 | 2 | rollout |" not in text
    (row,) = [line for line in text.splitlines() if line.startswith("| Pendulum-v1 | 2 | ")]
    assert "(state noise" not in card["algorithm"] + row
    with pytest.raises(IdrlError, match="no finished run"):
        zoo.file_run(tmp_path / "run" / "policy", filed)
    noisy = tmp_path / "noisy-teacher"  # the same policy, as if its run had trained with state noise
    shutil.copytree(teacher.parent, noisy)
    config = json.loads((noisy / "config.json").read_text())
    (noisy / "config.json").write_text(json.dumps({**config, "state_noise": 0.3}))
    entry = zoo.ship(tmp_path / "run", noisy)
    assert "teacher (state noise 0.3);" in entry.card["algorithm"]
    assert " (state noise 0.3) | head |" in zoo.report(runs=runs, filed=filed)


def test_ship_on_finish_ships_the_teacher_first_and_never_a_worse_or_short_run(
    teacher: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(zoo, "ZOO", tmp_path / "zoo")
    monkeypatch.setattr(zoo, "TEACHERS", tmp_path / "teachers")
    monkeypatch.setattr(zoo, "REPORT_EPISODES", 2)
    filed = tmp_path / "filed"
    train_vdpo(tiny(teacher, 400), tmp_path / "runs" / "run", progress=False)
    first = zoo.ship_finished(tmp_path / "runs" / "run", filed)
    assert [d.run_dir for d in first] == [teacher.parent, tmp_path / "runs" / "run"]
    assert all(d.entry is not None for d in first) and first[0].entry.is_teacher
    assert (filed / "runs" / "run" / "result.json").exists() and (
        filed / teacher.parent.parent.name / "teacher"
    ).exists()
    card = (tmp_path / "zoo" / "pendulum-v1-d2" / "card.json").read_text()
    again = zoo.ship_finished(tmp_path / "runs" / "run", filed)  # the teacher is shipped: left alone
    assert len(again) == 1 and again[0].entry is None and "validation return as high" in again[0].why_not
    assert (tmp_path / "zoo" / "pendulum-v1-d2" / "card.json").read_text() == card
    short = replace(tiny(teacher, 400), stop_at=1e9)
    train_vdpo(short, tmp_path / "runs" / "short", progress=False)
    (done,) = zoo.ship_finished(tmp_path / "runs" / "short", filed)
    assert (
        done.entry is None and "missed --stop-at" in done.why_not and done.filed == filed / "runs" / "short"
    )
    assert (tmp_path / "zoo" / "pendulum-v1-d2" / "card.json").read_text() == card


def test_a_shipped_teacher_is_restored_instead_of_trained(
    teacher: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(zoo, "TEACHERS", tmp_path / "teachers")
    monkeypatch.setattr(zoo, "REPORT_EPISODES", 2)
    entry = zoo.ship_teacher(teacher.parent)
    assert entry.path.name == "pendulum-v1-s0" and entry.card["evaluation"]["episodes"] == 2

    def train_teacher(*args: object, **kwargs: object) -> None:
        raise AssertionError("the shipped teacher was trained again")

    monkeypatch.setattr(vdpo_module, "train_teacher", train_teacher)
    run_dir, result = train_expert(
        TeacherConfig(env_id="Pendulum-v1"), tiny(teacher, 400), tmp_path / "runs", progress=False
    )
    restored = tmp_path / "runs" / "pendulum-v1" / "teacher-s0"
    assert_same_policy(teacher, restored / "best")
    assert json.loads((restored / "result.json").read_text()) == entry.card["result"]
    assert json.loads((run_dir / "config.json").read_text())["teacher"] == str(restored / "best")
    assert result["steps"] == 400
    assert not zoo.restore_teacher("Pendulum-v1", 0, restored)  # an existing run is left alone
    # a teacher trained with state noise is another teacher: the shipped one is not restored for it
    assert not zoo.restore_teacher("Pendulum-v1", 0, tmp_path / "noisy", state_noise=0.3)
    text = zoo.report(zoo=tmp_path / "no-zoo", runs=tmp_path / "no-runs", filed=tmp_path / "no-filed")
    assert "## Shipped teachers" in text and "| Pendulum-v1 | 0 | " in text
    with pytest.raises(IdrlError, match="not a delay-free teacher run"):
        zoo.ship_teacher(run_dir)


def test_stop_at_reads_a_return_or_the_papers_expert() -> None:
    assert stop_at_target("paper", "HalfCheetah-v4", 5) == 5451.92
    assert stop_at_target("12.5", "Hopper-v4", 7) == 12.5 and stop_at_target(None, "Hopper-v4", 5) is None
    with pytest.raises(IdrlError, match="no expert for InvertedPendulum-v4 at delay 25"):
        stop_at_target("paper", "InvertedPendulum-v4", 25)
    with pytest.raises(IdrlError, match="a return or 'paper'"):
        stop_at_target("high", "Hopper-v4", 5)
