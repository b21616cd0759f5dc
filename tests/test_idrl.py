"""IDRL: the discriminator separates expert from random data, rewards are finite, resume is exact."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import PENDULUM
from helpers import assert_same_policy, collect_both
from idrl_cli.main import main

from idrl.data.loader import load_dataset
from idrl.data.samplers import AugmentedSampler, DelayedSampler
from idrl.errors import IdrlError
from idrl.policy import load_policy
from idrl.train.adsac import ADSAC, ADSACConfig, SequenceReplay
from idrl.train.discriminator import Discriminator, DiscriminatorConfig
from idrl.train.idrl_trainer import IDRLConfig, train_idrl

TINY = ADSACConfig(hidden=(32, 32), learning_starts=100, batch_size=32, buffer_size=2000)
TINY_DISC = DiscriminatorConfig(hidden=(32, 32))


def tiny(dataset: str, steps: int, **kw: object) -> IDRLConfig:
    return IDRLConfig(
        dataset=dataset,
        steps=steps,
        eval_every=200,
        eval_episodes=2,
        checkpoint_every=100,
        adsac=TINY,
        disc=TINY_DISC,
        **kw,
    )


@pytest.fixture
def pendulum_dataset() -> str:
    _, path = collect_both(PENDULUM, 3, 3, dataset_id="test/pendulum-d3-v0")
    return str(path)


def test_windows_stop_at_episode_ends_and_the_cursor() -> None:
    replay = SequenceReplay(10, 1, 1, 1)
    for t in range(6):
        replay.add(
            x=[t], x_tau=[t], action=[0], next_x=[t + 1], next_x_tau=[t + 1], terminated=0.0, end=t == 2
        )
    rows, valid = replay.windows(np.array([0, 1, 2, 4, 5]), 3)
    np.testing.assert_array_equal(valid.numpy(), [[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 0], [1, 0, 0]])
    assert rows["x"][0, 2, 0] == 2


@pytest.mark.parametrize(
    "form, view", [("airl", "augmented"), ("logit", "augmented"), ("airl", "delayed"), ("shaped", "delayed")]
)
def test_discriminator_separates_expert_from_random_data(form: str, view: str, capsys) -> None:
    """The shipped InvertedPendulum-v4 D=5 expert's transitions against a random policy's, as IDRL sees
    them (augmented), as DAC does (delayed) and as AIRL does (delayed, shaped reward net)."""
    from idrl.data.collect import CollectConfig, collect
    from idrl.train.airl import AIRL_DISC

    torch.manual_seed(0)
    sampler = AugmentedSampler if view == "augmented" else DelayedSampler
    expert = sampler(load_dataset(collect(CollectConfig(n_episodes=2, num_envs=2), progress=False)))
    random = sampler(load_dataset(collect(CollectConfig(n_episodes=50, policy="random"), progress=False)))
    config = AIRL_DISC if form == "shaped" else DiscriminatorConfig(form=form)  # the defaults
    disc = Discriminator(9 if view == "augmented" else 4, 1, config)

    def inputs(batch) -> tuple:
        x = batch.x if view == "augmented" else batch.obs
        # The generator here is the uniform random policy on [-3, 3]: log pi = -log 6 everywhere.
        log_pi = None if form == "logit" else torch.full((len(x),), -np.log(6.0))
        if form != "shaped":
            return x, batch.action, log_pi
        return x, batch.action, log_pi, batch.next_obs, batch.terminated.float()

    for _ in range(800):
        metrics = disc.update(inputs(expert.sample(128)), inputs(random.sample(128)))
    accuracy = (metrics["disc_expert_accuracy"] + metrics["disc_replay_accuracy"]) / 2
    # Delayed, the first D steps of every episode show the same s_0 whoever acts: less to tell apart.
    if view == "augmented":
        assert metrics["disc_expert_accuracy"] > 0.75 and metrics["disc_replay_accuracy"] > 0.75
    assert accuracy > (0.75 if view == "augmented" else 0.65), metrics
    r_e, r_p = disc.reward(*inputs(expert.sample(512))), disc.reward(*inputs(random.sample(512)))
    assert torch.isfinite(r_e).all() and torch.isfinite(r_p).all() and r_e.mean() > r_p.mean() + 0.5


def test_terminations_lead_into_the_absorbing_state(tmp_path: Path) -> None:
    """InvertedPendulum episodes of a fresh policy end by falling: absorbing rows must appear."""
    from idrl.data.collect import CollectConfig, collect

    path = collect(CollectConfig(n_episodes=3, policy="random", delay=2), progress=False)
    cfg = IDRLConfig(
        dataset=str(path),
        steps=150,
        eval_every=150,
        eval_episodes=1,
        checkpoint_every=50,
        adsac=TINY,
        disc=TINY_DISC,
    )
    result = train_idrl(cfg, tmp_path / "run", progress=False)
    assert np.isfinite(result["final_validation_return"])
    state = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)["replay"]
    absorbing = state["absorbing"].numpy().astype(bool)
    assert absorbing.any()
    # every absorbing row follows a terminal row leading into it, and ends its window
    before = np.flatnonzero(absorbing) - 1
    assert np.all(state["next_absorbing"].numpy()[before] == 1) and np.all(state["end"].numpy()[absorbing])
    assert np.all(state["terminated"].numpy() == 0)  # with absorbing states nothing is terminal


@pytest.mark.parametrize("absorbing_log_pi", ["zero", "policy"])
def test_absorbing_rows_take_log_pi_zero_in_the_airl_form(absorbing_log_pi: str) -> None:
    """Expert and agent both take the absorbing state's zero action surely: log pi = 0 there, so the
    absorbing logit and reward do not depend on the actor's density at an input it never acts on."""
    from idrl.data.collect import CollectConfig, collect
    from idrl.data.loader import choose_episodes
    from idrl.train.idrl_trainer import make_agent

    data = load_dataset(collect(CollectConfig(n_episodes=3, policy="random", delay=2), progress=False))
    disc = replace(TINY_DISC, absorbing_log_pi=absorbing_log_pi)
    config = replace(tiny(str(data.path), 100), disc=disc)
    agent = make_agent(config, data, choose_episodes(data.num_episodes, None), torch.device("cpu"))
    x, a = torch.zeros(4, agent.spec.obs_dim), torch.zeros(4, 1)
    flag = torch.tensor([1.0, 0.0, 1.0, 0.0])
    actor = agent.adsac.actor.log_prob(x, a)
    log_pi = agent._log_pi(x, a, flag)
    if absorbing_log_pi == "zero":
        assert torch.equal(log_pi, torch.where(flag > 0, 0.0, actor))
    else:
        assert torch.equal(log_pi, actor)
    before = agent.reward(x, a, flag)
    with torch.no_grad():
        agent.adsac.actor.trunk[-1].bias.add_(0.7)  # another actor, same discriminator
    after = agent.reward(x, a, flag)
    absorbing_same = torch.equal(before[flag > 0], after[flag > 0])
    assert absorbing_same == (absorbing_log_pi == "zero") and not torch.equal(
        before[flag == 0], after[flag == 0]
    )
    with pytest.raises(IdrlError, match="absorbing_log_pi must be zero or policy"):
        DiscriminatorConfig(absorbing_log_pi="one")


def test_a_run_older_than_absorbing_log_pi_is_not_resumed_with_the_new_rule(
    pendulum_dataset: str, tmp_path: Path
) -> None:
    """A config saved before `disc.absorbing_log_pi` existed had the actor's log pi there ("policy"):
    resuming it under today's default would mix two algorithms in one run."""
    run = tmp_path / "old"
    train_idrl(tiny(pendulum_dataset, 300), run, progress=False)
    saved = json.loads((run / "config.json").read_text())
    del saved["disc"]["absorbing_log_pi"]
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(IdrlError, match="started with another config"):
        train_idrl(tiny(pendulum_dataset, 400), run, resume=True, progress=False)
    old_rule = replace(tiny(pendulum_dataset, 400), disc=replace(TINY_DISC, absorbing_log_pi="policy"))
    assert train_idrl(old_rule, run, resume=True, progress=False)["steps"] == 400


@pytest.mark.parametrize(
    "algo, observation, x_dim",
    [("idrl", "augmented", 3 + 3 * 1), ("idrl-noaux", "augmented", 6), ("dac", "delayed", 3)],
)
def test_trains_and_exports_the_acting_actor(
    pendulum_dataset: str, tmp_path: Path, algo: str, observation: str, x_dim: int
) -> None:
    result = train_idrl(tiny(pendulum_dataset, 400, algo=algo), tmp_path / "run", progress=False)
    assert np.isfinite(result["final_validation_return"]) and result["n_traj"] == 3 and result["algo"] == algo
    policy = load_policy(tmp_path / "run" / "policy")
    assert policy.spec.name == algo and policy.spec.observation == observation and policy.spec.delay == 3
    assert policy.spec.obs_dim == x_dim
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["algo"] == algo and config["adsac"]["auxiliary"] == (algo == "idrl")


def test_without_the_auxiliary_it_is_sac_on_the_actors_input() -> None:
    """idrl-noaux and dac: one actor, critics on the actor's own input (plus the absorbing flag)."""
    plain = ADSAC(6, 0, 1, np.array([-2.0]), np.array([2.0]), replace(TINY, auxiliary=False))
    assert not hasattr(plain, "aux_actor") and set(plain.opts) == {"actor", "critic", "alpha"}
    assert plain.critic.q1[0].in_features == 6 + 1 + 1  # x, absorbing flag, action


def test_a_run_older_than_a_config_field_resumes_while_the_field_keeps_its_default(
    pendulum_dataset: str, tmp_path: Path
) -> None:
    run = tmp_path / "old"
    train_idrl(tiny(pendulum_dataset, 300), run, progress=False)
    saved = json.loads((run / "config.json").read_text())
    del saved["algo"], saved["adsac"]["auxiliary"]  # as a run written before those fields existed
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(IdrlError, match="started with another config"):
        train_idrl(tiny(pendulum_dataset, 400, algo="dac"), run, resume=True, progress=False)
    assert train_idrl(tiny(pendulum_dataset, 400), run, resume=True, progress=False)["steps"] == 400


@pytest.mark.parametrize("algo", ["idrl", "dac"])
def test_resume_repeats_the_run_exactly(pendulum_dataset: str, tmp_path: Path, algo: str) -> None:
    train_idrl(tiny(pendulum_dataset, 600, algo=algo), tmp_path / "straight", progress=False)
    train_idrl(tiny(pendulum_dataset, 300, algo=algo), tmp_path / "resumed", progress=False)
    result = train_idrl(
        tiny(pendulum_dataset, 600, algo=algo), tmp_path / "resumed", resume=True, progress=False
    )
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "resumed" / "policy")
    segments = result["segments"]  # where and under what code each stretch of the run trained
    assert [s["steps"] for s in segments] == [[0, 200], [200, 600]]  # its checkpoint: the episode end
    assert all(
        s["cpu"] == result["hardware"]["cpu"] and s["git_commit"] == result["git_commit"] for s in segments
    )
    assert sum(s["wall_s"] for s in segments) == pytest.approx(result["wall_s"])


def test_a_stop_request_checkpoints_at_the_episode_end_and_resumes_exactly(
    pendulum_dataset: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C (as the flag the handler sets) mid-episode: the episode finishes, a checkpoint is written
    there although none was due, the run stops, and resumed it equals a run that never stopped."""
    from idrl import interrupt

    train_idrl(tiny(pendulum_dataset, 700), tmp_path / "straight", progress=False)
    config = replace(tiny(pendulum_dataset, 700), checkpoint_every=10_000)  # none due before the end
    monkeypatch.setattr(interrupt, "requested", lambda: True)  # asked during the first episode
    with pytest.raises(KeyboardInterrupt):
        train_idrl(config, tmp_path / "stopped", progress=False)
    state = torch.load(tmp_path / "stopped" / "checkpoint.pt", weights_only=True)
    assert state["step"] == 200 and state["episode"] == 1  # Pendulum-v1: 200-step episodes
    monkeypatch.setattr(interrupt, "requested", lambda: False)
    train_idrl(config, tmp_path / "stopped", resume=True, progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "stopped" / "policy")


def test_a_stop_requested_during_a_validation_waits_for_the_episode_end(
    pendulum_dataset: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The validation's episodes are not cut short by a stop asked meanwhile (a sweep's time limit,
    a first Ctrl-C): it is logged, and the run checkpoints at the episode's end, then stops."""
    from idrl import interrupt
    from idrl.policy import RandomPolicy
    from idrl.train import loop

    real = loop.evaluate

    def asked_meanwhile(policy: object, *args: object) -> object:
        if not isinstance(policy, RandomPolicy):  # a validation, not the random reference before
            interrupt.request()
        return real(policy, *args)

    monkeypatch.setattr(loop, "evaluate", asked_meanwhile)
    config = replace(tiny(pendulum_dataset, 700), checkpoint_every=10_000)  # none due before the end
    try:
        with pytest.raises(KeyboardInterrupt):
            train_idrl(config, tmp_path / "run", progress=False)
    finally:
        interrupt._requested.clear()
    assert torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)["step"] == 200
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "eval/return" in r] == [200]  # the first validation, whole


def test_aux_delay_supported_and_bounded(pendulum_dataset: str, tmp_path: Path) -> None:
    result = train_idrl(tiny(pendulum_dataset, 200, aux_delay=2), tmp_path / "tau", progress=False)
    assert np.isfinite(result["final_validation_return"])
    with pytest.raises(IdrlError, match=r"--aux-delay must lie in 0\.\.2"):
        train_idrl(tiny(pendulum_dataset, 200, aux_delay=3), tmp_path / "bad", progress=False)
    with pytest.raises(IdrlError, match="applies to --algo idrl only"):
        train_idrl(tiny(pendulum_dataset, 200, aux_delay=1, algo="dac"), tmp_path / "bad", progress=False)


def test_expert_batches_come_from_the_chosen_trajectories(pendulum_dataset: str) -> None:
    data = load_dataset(pendulum_dataset)
    assert AugmentedSampler(data, episodes=[1]).num_transitions == data.lengths[1]


def test_device_choice_is_checked(pendulum_dataset: str, tmp_path: Path) -> None:
    if not torch.cuda.is_available():
        with pytest.raises(IdrlError, match="no CUDA device"):
            train_idrl(tiny(pendulum_dataset, 100, device="cuda"), tmp_path / "cuda", progress=False)
    with pytest.raises(IdrlError, match="--device must be"):
        train_idrl(tiny(pendulum_dataset, 100, device="tpu"), tmp_path / "tpu", progress=False)


def test_bf16_autocast_runs_and_stays_finite(pendulum_dataset: str, tmp_path: Path) -> None:
    result = train_idrl(tiny(pendulum_dataset, 300, bf16=True), tmp_path / "bf16", progress=False)
    assert np.isfinite(result["final_validation_return"])
    rows = (tmp_path / "bf16" / "metrics.jsonl").read_text()
    assert "NaN" not in rows and "Infinity" not in rows
    weights = load_policy(tmp_path / "bf16" / "policy").actor.state_dict()
    assert all(w.dtype == torch.float32 and torch.isfinite(w).all() for w in weights.values())


def test_an_optimiser_step_under_autocast_is_seen_by_the_next_forward_pass() -> None:
    """Autocast caches bf16 copies of the weights for its whole region: every step must drop them, or
    the rest of a --bf16 update (rewards, the second actor step) runs on the weights of before it."""
    from idrl.train.updates import gradient_step

    torch.manual_seed(0)
    net, x = torch.nn.Linear(4, 1), torch.randn(8, 4)
    opt = torch.optim.SGD(net.parameters(), lr=1.0)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        before = net(x)
        gradient_step(opt, net(x).float().pow(2).mean())
        after = net(x)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        fresh = net(x)
    assert torch.equal(after, fresh) and not torch.equal(before, after)


def test_bf16_runs_get_their_own_default_folder(pendulum_dataset: str) -> None:
    from idrl.train.loop import default_run_dir

    plain = default_run_dir("runs", "idrl", pendulum_dataset, 3, 0)
    assert default_run_dir("runs", "idrl", pendulum_dataset, 3, 0, bf16=True) == (
        Path("runs") / "idrl+bf16" / plain.relative_to("runs/idrl")
    )


@pytest.mark.parametrize("augmented", [False, True])
def test_bc_matches_the_expert_far_better_than_chance(augmented: bool, tmp_path: Path) -> None:
    """On the shipped expert's InvertedPendulum-v4 D=5 data, BC's actions approach the expert's."""
    from idrl.data.collect import CollectConfig, collect
    from idrl.train.bc import BCConfig, train_bc

    path = collect(CollectConfig(n_episodes=4, num_envs=4), progress=False)
    cfg = BCConfig(dataset=str(path), augmented=augmented, max_updates=1500, check_every=250, eval_episodes=1)
    result = train_bc(cfg, tmp_path / "bc", progress=False)
    data = load_dataset(path)
    policy = load_policy(tmp_path / "bc" / "policy")
    batch = (AugmentedSampler(data) if augmented else DelayedSampler(data)).transitions(
        np.arange(data.num_steps)
    )
    x = batch.x if augmented else batch.obs
    err = np.mean((policy.act(x.numpy()) - batch.action.numpy()) ** 2)
    chance = np.mean(
        (np.random.default_rng(0).uniform(-3, 3, batch.action.shape) - batch.action.numpy()) ** 2
    )
    assert err < chance / 5 and result["validation_episodes"] == 1
    assert policy.spec.name == ("bc-aug" if augmented else "bc")


def test_results_are_filed_and_reported(pendulum_dataset: str, tmp_path: Path) -> None:
    from idrl.experiments.report import archive, read_results, render

    train_idrl(tiny(pendulum_dataset, 200), tmp_path / "runs" / "ds" / "n3-s0", progress=False)
    folder = archive(tmp_path / "runs" / "ds" / "n3-s0", tmp_path / "results")
    assert (folder / "eval.json").exists() and (folder / "policy" / "model.safetensors").exists()
    evaluation = json.loads((folder / "eval.json").read_text())
    assert evaluation["seed_set"] == 2 and evaluation["best"]["seed_set"] == 2  # report seeds, not validation
    assert (folder / "best" / "model.safetensors").exists()
    from idrl.experiments.report import reference_rows

    reference_rows("InvertedPendulum-v4", 5, tmp_path / "results", episodes=3)
    from idrl.experiments.report import curves

    figures = curves(read_results(tmp_path / "results"), tmp_path / "figures")
    assert [f.name for f in figures] == ["pendulum-v1.png"] and figures[0].stat().st_size > 1000
    table = render(read_results(tmp_path / "results"), figures, relative_to=tmp_path)
    assert "![pendulum-v1](figures/pendulum-v1.png)" in table
    best = f"{evaluation['best']['return_mean']:.2f} +- 0.00"
    assert f"| idrl | Pendulum-v1 | 3 | 3 | 1 | {evaluation['return_mean']:.2f} +- 0.00 | {best} |" in table
    assert "| InvertedPendulum-v4 | 5 |" in table and "oracle" in table
    new = tmp_path / "new"  # `idrl report` into folders that do not exist yet
    args = [
        "--out",
        str(new / "results.md"),
        "--figures",
        str(new / "figures"),
        "--latex",
        str(new / "results.tex"),
    ]
    assert main(["report", str(tmp_path / "results"), *args]) == 0
    assert "| idrl | Pendulum-v1 | 3 | 3 | 1 |" in (new / "results.md").read_text()
    assert (new / "results.tex").exists() and (new / "figures" / "pendulum-v1.png").exists()


def test_a_run_under_way_is_shown_apart_until_it_is_filed(pendulum_dataset: str, tmp_path: Path) -> None:
    """A snapshot files the curve so far (validation seeds) and the report shows it in its own
    section; filing the finished run replaces it. A run under way is one without result.json."""
    from idrl.errors import IdrlError
    from idrl.experiments.report import archive, progress_curves, read_results, render, snapshot

    run = tmp_path / "runs" / "idrl" / "ds" / "n3-s0"
    train_idrl(tiny(pendulum_dataset, 400), run, progress=False)
    with pytest.raises(IdrlError, match="has finished"):
        snapshot(run, tmp_path / "results")
    finished = (run / "result.json").read_text()
    (run / "result.json").unlink()
    folder = snapshot(run, tmp_path / "results")
    status = json.loads((folder / "progress.json").read_text())
    assert (status["algo"], status["env_id"], status["delay"], status["n_traj"]) == (
        "idrl",
        "Pendulum-v1",
        3,
        3,
    )
    assert status["budget"] == 400 and status["latest_validation"]["step"] == 400
    assert (folder / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()
    figures = progress_curves(read_results(tmp_path / "results"), tmp_path / "figures")
    assert [f.name for f in figures] == ["progress-idrl-pendulum-v1-d3-n3-s0.png"]
    text = render(read_results(tmp_path / "results"), relative_to=tmp_path, progress_figures=figures)
    assert "## Runs under way" in text and "| idrl | Pendulum-v1 | 3 | 3 | 0 | " in text
    assert "![progress-idrl-pendulum-v1-d3-n3-s0](figures/progress-idrl-pendulum-v1-d3-n3-s0.png)" in text
    assert "| idrl | Pendulum-v1 | 3 | 3 | 1 |" not in text  # not in the results table
    (run / "result.json").write_text(finished)
    archive(run, tmp_path / "results")
    assert not folder.exists() and "## Runs under way" not in render(read_results(tmp_path / "results"))
    assert not (tmp_path / "results" / "progress" / "idrl").exists()  # no empty folders left
    assert progress_curves(read_results(tmp_path / "results"), tmp_path / "figures") == []
    assert not list((tmp_path / "figures").glob("progress-*"))  # its figure went with the snapshot
    assert progress_curves(read_results(tmp_path / "results"), tmp_path / "figures") == []
    assert not figures[0].exists()  # the figure of a run filed since is gone


def test_paper_layout_tables_and_aggregate_from_a_fixture_folder(tmp_path: Path) -> None:
    """Hand-made result files: the expected cells, the bold best, the normalised IQM and LaTeX."""
    from idrl.experiments.report import read_results, render, render_latex

    def filed(algo: str, delay: int, seed: int, ret: float) -> None:
        folder = tmp_path / "runs" / algo / f"ds-d{delay}" / f"n100-s{seed}"
        folder.mkdir(parents=True)
        result = {"env_id": "Task-v0", "delay": delay, "n_traj": 100, "seed": seed, "expert_return": 110.0}
        (folder / "result.json").write_text(json.dumps(result))
        (folder / "eval.json").write_text(json.dumps({"return_mean": ret, "return_std": 0.0}))

    for seed, (a, b) in enumerate([(100.0, 30.0), (110.0, 10.0), (90.0, 20.0), (1000.0, 20.0)]):
        filed("idrl", 5, seed, a)
        filed("dac", 5, seed, b)
    filed("dac", 10, 0, 50.0)
    (tmp_path / "reference").mkdir()
    reference = {
        "env_id": "Task-v0",
        "delay": 5,
        "rows": {"random": {"return_mean": 10.0, "return_std": 0.0}},
    }
    (tmp_path / "reference" / "task-v0-d5.json").write_text(json.dumps(reference))
    (tmp_path / "variants" / "old-rule").mkdir(parents=True)
    (tmp_path / "variants" / "old-rule" / "README.md").write_text("# Variant: the old rule\n\nWhy.\n")
    old_run = tmp_path / "variants" / "old-rule" / "runs" / "idrl" / "ds-d5" / "n100-s9"
    old_run.mkdir(parents=True)
    (old_run / "result.json").write_text(
        json.dumps({"env_id": "Task-v0", "delay": 5, "n_traj": 100, "seed": 9})
    )
    (old_run / "eval.json").write_text(json.dumps({"return_mean": 0.0, "return_std": 0.0}))
    text = render(read_results(tmp_path))
    assert f"- `{(tmp_path / 'variants' / 'old-rule').as_posix()}`: Variant: the old rule" in text
    assert (
        "| Task-v0 | 5 | 110.00 | 20.00 ± 7.07 (4) | **325.00 ± 389.78 (4)** |" in text
    )  # dac, idrl columns (the variant's runs are not in them)
    assert "| Task-v0 | 10 | 110.00 | **50.00 ± 0.00 (1)** | - |" in text
    # idrl normalised: 0.9, 1.0, 0.8, 9.9 -> IQM of the middle two = 0.95; dac's settings lack D=10's reference
    assert "| idrl | 4 | 1 | 0.950 |" in text and "| dac | 4 | 1 | 0.100 |" in text
    tex = render_latex(read_results(tmp_path))
    assert "\\textbf{325.00 $\\pm$ 389.78 (4)}" in tex and tex.count("\\begin{table}") == 3


def test_the_report_lists_the_dataset_checksums_the_runs_learnt_from(tmp_path: Path) -> None:
    """Per dataset id: each recorded content checksum with its runs, and whether it is the manifest's."""
    from idrl.data.manifest import find_entry
    from idrl.experiments.report import read_results, render

    dataset = "idrl/invertedpendulum-v4-d5-expert-v0"
    manifests = find_entry(dataset).checksum
    for seed, checksum in enumerate([manifests, manifests, "sha256:other", None]):
        folder = tmp_path / "runs" / "idrl" / "ds-d5" / f"n10-s{seed}"
        folder.mkdir(parents=True)
        result = {"env_id": "InvertedPendulum-v4", "delay": 5, "n_traj": 10, "seed": seed, "dataset": dataset}
        if checksum is not None:
            result["dataset_checksum"] = checksum
        (folder / "result.json").write_text(json.dumps(result))
        (folder / "eval.json").write_text(json.dumps({"return_mean": 1.0, "return_std": 0.0}))
    text = render(read_results(tmp_path))
    assert "## Datasets the runs learnt from" in text
    assert f"| {dataset} | `{manifests}` | 2 | the manifest's checksum |" in text
    assert f"| {dataset} | `sha256:other` | 1 | not there |" in text
    assert f"| {dataset} | not recorded | 1 | - |" in text


def airl_tiny(dataset: str, steps: int):
    from idrl.train.airl import AIRLConfig
    from idrl.train.ppo import PPOConfig

    # No annealing here: the resume test stops runs by giving a smaller budget, and an annealed
    # learning rate follows the budget (a real interruption keeps it; the budget change would not).
    ppo = PPOConfig(hidden=(16, 16), num_steps=128, num_minibatches=4, update_epochs=2, anneal_lr=False)
    return AIRLConfig(dataset=dataset, steps=steps, eval_every=256, eval_episodes=2, checkpoint_every=100,
                      disc_updates=4, disc_batch=64, ppo=ppo)  # fmt: skip


def test_airl_trains_exports_normalised_policy_and_resumes(tmp_path: Path) -> None:
    from idrl.data.collect import CollectConfig, collect
    from idrl.train.airl import train_airl

    path = str(collect(CollectConfig(n_episodes=4, num_envs=4), progress=False))  # the shipped expert, D=5
    result = train_airl(airl_tiny(path, 1024), tmp_path / "straight", progress=False)
    assert np.isfinite(result["final_validation_return"]) and result["algo"] == "airl"
    policy = load_policy(tmp_path / "straight" / "policy")
    assert (
        policy.spec.name == "airl" and policy.spec.observation == "delayed" and len(policy.spec.obs_mean) == 4
    )
    assert all(s > 0 for s in policy.spec.obs_std)
    rows = [json.loads(line) for line in (tmp_path / "straight" / "metrics.jsonl").read_text().splitlines()]
    accuracy = [r["train/disc_expert_accuracy"] for r in rows if "train/disc_expert_accuracy" in r]
    assert accuracy  # the discriminator was trained and logged
    train_airl(airl_tiny(path, 500), tmp_path / "resumed", progress=False)  # stops mid-rollout
    train_airl(airl_tiny(path, 1024), tmp_path / "resumed", resume=True, progress=False)
    assert_same_policy(tmp_path / "straight" / "policy", tmp_path / "resumed" / "policy")


def test_ppo_advantages_stop_at_episode_ends_and_bootstrap_time_limits() -> None:
    from idrl.train.ppo import gae

    rewards, values, next_values = np.ones(4), np.zeros(4), np.full(4, 10.0)
    terminated, ends = np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 1.0, 1.0, 0.0])
    adv, _ = gae(rewards, values, next_values, terminated, ends, gamma=0.5, lam=1.0)
    # step 1 terminates: no bootstrap; step 2 is cut by a time limit: bootstraps from V(s'), stops there
    assert adv[1] == 1.0 and adv[2] == 1.0 + 0.5 * 10.0 and adv[0] == 1.0 + 0.5 * 10.0 + 0.5 * adv[1]
    assert adv[3] == 1.0 + 0.5 * 10.0


@pytest.fixture
def constant_expert_dataset(tmp_path: Path) -> str:
    """Pendulum-v1 under delay 2 from an 'expert' that always pushes with +1.5, whatever it sees."""
    from idrl.data.collect import CollectConfig, collect
    from idrl.experts.teacher import actor_spec
    from idrl.policy import ActorPolicy, save_policy

    spec = actor_spec("constant", PENDULUM, 2, "delayed", 3, 1, (8,), np.array([-2.0]), np.array([2.0]))
    expert = ActorPolicy.build(spec)
    with torch.no_grad():
        for p in expert.actor.parameters():
            p.zero_()
        expert.actor.trunk[-1].bias[0] = float(np.arctanh(1.5 / 2.0))  # mean action 1.5 everywhere
    save_policy(expert, tmp_path / "constant")
    config = CollectConfig(env_id=PENDULUM, delay=2, n_episodes=3, policy=str(tmp_path / "constant"))
    return str(collect(config, progress=False))


@pytest.mark.parametrize("algo", ["idrl", "idrl-noaux", "dac", "airl"])
def test_adversarial_imitation_moves_the_policy_to_the_experts_action(
    constant_expert_dataset: str, tmp_path: Path, algo: str
) -> None:
    """The easy case for each adversarial trainer: the expert's action is +1.5 in every state, so
    the discriminator's reward alone must pull the policy there from an untrained actor's mean
    action near 0. Tiny budgets: 1,500 steps off-policy, 20,480 for AIRL's PPO (its default budget
    is 10x as well)."""
    from idrl.train.airl import AIRLConfig, train_airl
    from idrl.train.ppo import PPOConfig

    if algo == "airl":
        ppo = PPOConfig(hidden=(32, 32), num_steps=256, num_minibatches=4, update_epochs=4)
        config = AIRLConfig(dataset=constant_expert_dataset, steps=20_480, eval_every=20_480, eval_episodes=1,
                            checkpoint_every=20_480, disc_batch=64, ppo=ppo)  # fmt: skip
        train_airl(config, tmp_path / "run", progress=False)
    else:
        adsac = ADSACConfig(hidden=(32, 32), learning_starts=200, batch_size=64, buffer_size=5000)
        config = IDRLConfig(dataset=constant_expert_dataset, algo=algo, steps=1500, eval_every=1500, eval_episodes=1,
                            checkpoint_every=1500, adsac=adsac, disc=TINY_DISC)  # fmt: skip
        train_idrl(config, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run" / "policy")
    sampler = AugmentedSampler if policy.spec.observation == "augmented" else DelayedSampler
    batch = sampler(load_dataset(constant_expert_dataset)).sample(256)
    actions = policy.act((batch.x if policy.spec.observation == "augmented" else batch.obs).numpy())
    assert actions.mean() > 0.75, actions.mean()  # over half the way from 0 to the expert's 1.5


def test_resume_drops_redone_rows_and_a_line_cut_short(tmp_path: Path) -> None:
    """A process killed while appending leaves half a line: resuming drops it with the redone rows."""
    from idrl.train.logger import RunLogger

    rows = [json.dumps({"step": s, "x": 1.0}) for s in (1000, 2000, 3000)]
    (tmp_path / "metrics.jsonl").write_text("\n".join(rows) + '\n{"step": 40')
    RunLogger(tmp_path, resume_step=2000).close()
    assert (tmp_path / "metrics.jsonl").read_text() == "".join(f"{r}\n" for r in rows[:2])
