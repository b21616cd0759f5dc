"""`idrl collect` and the datasets commands: what they write, and every bad input they refuse."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import minari
import numpy as np
import pytest
import torch
from conftest import IP
from idrl_cli.main import main

from idrl.data.loader import load_dataset
from idrl.policy import ActorPolicy, PolicySpec, save_policy

DEFAULT_ID = "idrl/invertedpendulum-v4-d5-random-v0"


def run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys: pytest.CaptureFixture, *args: str, match: str) -> str:
    """Run a command that must fail on bad input: exit 2, one stderr line naming the problem."""
    code, _, err = run(capsys, *args)
    lines = [line for line in err.splitlines() if line.strip() and "ep/s" not in line]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("idrl: error:"), err
    assert match in lines[0] and "Traceback" not in err
    return lines[0]


def collect(capsys, *extra: str) -> tuple[int, str, str]:
    return run(
        capsys, "collect", "--env", IP, "--delay", "5", "--n", "10", "--policy", "random", "--quiet", *extra
    )


def test_collect_writes_a_dataset_minari_and_idrl_accept(capsys, minari_root: Path) -> None:
    code, out, _ = collect(capsys)
    assert code == 0 and str(minari_root / DEFAULT_ID) in out
    dataset = minari.load_dataset(DEFAULT_ID)
    assert dataset.total_episodes == 10
    meta = dataset.storage.metadata["idrl"]
    assert meta["delay"] == 5 and meta["env_id"] == IP and meta["pre_actions"] == "zeros"
    assert meta["policy"]["name"] == "random" and meta["num_episodes"] == 10 and meta["format_version"] == 1
    assert meta["command"].startswith("idrl ") and meta["software"]["minari"] == minari.__version__
    code, out, _ = run(capsys, "datasets", "check", DEFAULT_ID)
    assert (
        code == 0
        and out.startswith(f"OK {DEFAULT_ID}")
        and "delay        5" in out
        and "episodes     10" in out
        and re.search(r"checksum     sha256:[0-9a-f]{64} \(not ", out)  # not the manifest's 1,000 episodes
    )
    code, out, _ = run(capsys, "datasets", "list")
    assert DEFAULT_ID in out
    code, out, _ = run(capsys, "datasets", "show", DEFAULT_ID)
    assert code == 0 and "delay        5" in out
    from minari.cli import app
    from typer.testing import CliRunner

    shown = CliRunner().invoke(app, ["show", DEFAULT_ID])
    assert shown.exit_code == 0 and "InvertedPendulum-v4" in shown.output


def test_out_dir_and_custom_id(capsys, tmp_path: Path) -> None:
    code, _, _ = collect(capsys, "--out", str(tmp_path / "elsewhere"), "--dataset-id", "me/pendulum-test-v3")
    assert code == 0
    folder = tmp_path / "elsewhere" / "me" / "pendulum-test-v3"
    assert load_dataset(folder).num_episodes == 10
    assert load_dataset(folder / "data" / "main_data.hdf5").num_episodes == 10
    assert load_dataset("me/pendulum-test-v3", root=tmp_path / "elsewhere").num_episodes == 10


def test_same_data_for_any_number_of_vector_envs(capsys) -> None:
    collect(capsys, "--dataset-id", "tt/one-v0", "--num-envs", "1", "--pre-actions", "random")
    collect(capsys, "--dataset-id", "tt/three-v0", "--num-envs", "3", "--pre-actions", "random")
    collect(
        capsys, "--dataset-id", "tt/procs-v0", "--num-envs", "2", "--processes", "--pre-actions", "random"
    )
    a = load_dataset("tt/one-v0")
    for other in (load_dataset("tt/three-v0"), load_dataset("tt/procs-v0")):
        for field in ("observations", "actions", "rewards", "terminations", "pre_actions"):
            np.testing.assert_array_equal(getattr(a, field), getattr(other, field))


def test_existing_dataset_is_refused_then_replaced_with_force(capsys, minari_root: Path) -> None:
    collect(capsys)
    before = (minari_root / DEFAULT_ID / "data" / "main_data.hdf5").read_bytes()
    refused(
        capsys,
        "collect",
        "--env",
        IP,
        "--delay",
        "5",
        "--n",
        "3",
        "--policy",
        "random",
        "--quiet",
        match="already exists",
    )
    assert (minari_root / DEFAULT_ID / "data" / "main_data.hdf5").read_bytes() == before
    code, _, _ = collect(capsys, "--force", "--seed", "9")
    assert code == 0 and load_dataset(DEFAULT_ID).meta.seed == 9
    assert not [p for p in (minari_root / "idrl").iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(
    "args, match",
    [
        (["--env", "NoSuchEnv-v0"], "unknown environment"),
        (["--delay", "-1"], "non-negative integer"),
        (["--delay", "2.5"], "not a valid integer"),
        (["--n", "0"], "--n must be at least 1"),
        (["--num-envs", "0"], "--num-envs must be at least 1"),
        (["--dataset-id", "no-namespace-v0"], "bad dataset id"),
        (["--dataset-id", "x/name-without-version"], "bad dataset id"),
        (["--policy", "/no/such/policy"], "no policy at"),
        (
            ["--env", "Pendulum-v1", "--delay", "3"],
            "no shipped expert for Pendulum-v1 with delay 3; shipped:",
        ),
    ],
)
def test_bad_collect_input(capsys, minari_root: Path, args: list[str], match: str) -> None:
    refused(capsys, "collect", "--quiet", *args, match=match)
    assert not (minari_root / "idrl").exists() or not any((minari_root / "idrl").glob("*/data"))


def _policy(tmp_path: Path, env_id: str, obs_dim: int, act_dim: int, delay: int = 5) -> Path:
    spec = PolicySpec(
        "tiny", env_id, delay, "zeros", "delayed", obs_dim, act_dim, (8,), (-1.0,) * act_dim, (1.0,) * act_dim
    )
    return save_policy(ActorPolicy.build(spec), tmp_path / f"policy-{env_id}-{delay}")


def test_policy_file_for_another_env_or_delay_is_refused(capsys, tmp_path: Path) -> None:
    hopper = _policy(tmp_path, "Hopper-v4", 11, 3)
    refused(
        capsys,
        "collect",
        "--env",
        IP,
        "--delay",
        "5",
        "--policy",
        str(hopper),
        "--quiet",
        match="is for Hopper-v4",
    )
    other_delay = _policy(tmp_path, IP, 4, 1, delay=10)
    refused(
        capsys,
        "collect",
        "--env",
        IP,
        "--delay",
        "5",
        "--policy",
        str(other_delay),
        "--quiet",
        match="delay 10",
    )
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "policy.json").write_text("{not json")
    (tmp_path / "broken" / "model.safetensors").write_bytes(b"xx")
    refused(
        capsys, "collect", "--policy", str(tmp_path / "broken"), "--quiet", match="cannot read the policy"
    )


def test_a_policy_file_collects_and_is_recorded(capsys, tmp_path: Path) -> None:
    path = _policy(tmp_path, IP, 4, 1)
    code, _, err = collect(capsys, "--policy", str(path), "--dataset-id", "tt/policy-v0")
    assert code == 0, err
    meta = load_dataset("tt/policy-v0").meta
    assert meta.policy.name == "tiny" and len(meta.policy.checkpoint_hash) == 64


@pytest.fixture
def dataset_file(capsys, minari_root: Path) -> Path:
    collect(capsys)
    return minari_root / DEFAULT_ID / "data" / "main_data.hdf5"


def test_missing_truncated_and_corrupt_files(capsys, dataset_file: Path) -> None:
    data = dataset_file.read_bytes()
    dataset_file.write_bytes(data[: len(data) // 2])
    refused(capsys, "datasets", "check", DEFAULT_ID, match="truncated or corrupt")
    dataset_file.write_bytes(b"\x00garbage" * 100)
    refused(capsys, "datasets", "check", DEFAULT_ID, match="truncated or corrupt")
    dataset_file.unlink()
    refused(capsys, "datasets", "check", DEFAULT_ID, match="truncated or corrupt")
    refused(
        capsys, "datasets", "check", "idrl/never-collected-v0", match="no dataset idrl/never-collected-v0"
    )
    refused(capsys, "datasets", "check", "./no/such/dir", match="no dataset at")


def test_metadata_without_delay(capsys, dataset_file: Path) -> None:
    meta_file = dataset_file.parent / "metadata.json"
    raw = json.loads(meta_file.read_text())
    del raw["idrl"]["delay"]
    meta_file.write_text(json.dumps(raw))
    refused(capsys, "datasets", "check", DEFAULT_ID, match="malformed idrl metadata")
    del raw["idrl"]
    meta_file.write_text(json.dumps(raw))
    refused(capsys, "datasets", "check", DEFAULT_ID, match="no idrl metadata")
    meta_file.write_text("{")
    refused(capsys, "datasets", "check", DEFAULT_ID, match="cannot read the metadata")


def test_inconsistent_shapes(capsys, dataset_file: Path) -> None:
    with h5py.File(dataset_file, "a") as file:
        actions = file["episode_2/actions"][()]
        del file["episode_2/actions"]
        file["episode_2/actions"] = actions[:-1]
    refused(capsys, "datasets", "check", DEFAULT_ID, match="inconsistent shapes")


def test_observations_that_are_not_delayed_states_fail_the_check(capsys, dataset_file: Path) -> None:
    with h5py.File(dataset_file, "a") as file:
        file["episode_1/observations"][0] += 1.0
    refused(capsys, "datasets", "check", DEFAULT_ID, match="not its states delayed by 5")


def test_missing_pre_actions(capsys, dataset_file: Path) -> None:
    with h5py.File(dataset_file, "a") as file:
        del file["episode_0"].attrs["pre_actions"]
    refused(capsys, "datasets", "check", DEFAULT_ID, match="pre-episode actions")


def test_interrupt_mid_write_leaves_nothing_and_keeps_the_old(capsys, minari_root: Path, monkeypatch) -> None:
    """Ctrl-C after some episodes were already written: no dataset, and a --force target survives."""
    import idrl.data.writer as writer
    import idrl.rollout as rollout

    real = rollout.rollouts

    def interrupted(*args, **kwargs):
        for i, ep in enumerate(real(*args, **kwargs)):
            if i == 7:
                raise KeyboardInterrupt
            yield ep

    monkeypatch.setattr(writer, "CHUNK_EPISODES", 2)
    monkeypatch.setattr(rollout, "rollouts", interrupted)
    code, _, err = collect(capsys)
    assert code == 130 and "nothing half-written was left" in err
    assert not (minari_root / DEFAULT_ID).exists()
    monkeypatch.setattr(rollout, "rollouts", real)
    collect(capsys)
    before = load_dataset(DEFAULT_ID).observations
    monkeypatch.setattr(rollout, "rollouts", interrupted)
    code, _, _ = collect(capsys, "--force", "--seed", "3")
    assert code == 130
    np.testing.assert_array_equal(load_dataset(DEFAULT_ID).observations, before)
    assert sorted(p.name for p in (minari_root / "idrl").iterdir()) == [
        DEFAULT_ID.split("/")[1],
        "namespace_metadata.json",
    ]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_signal_during_collect_leaves_no_dataset(minari_root: Path, sig: signal.Signals) -> None:
    """A real process, stopped mid-collection: no dataset appears under the id."""
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root)}
    cmd = [
        sys.executable,
        "-m",
        "idrl_cli.main",
        "collect",
        "--env",
        "Pendulum-v1",
        "--delay",
        "2",
        "--n",
        "100000",
        "--policy",
        "random",
    ]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not list(minari_root.glob("idrl/.idrl-tmp-*/idrl/*/data/main_data.hdf5")):  # writing has begun
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert not (minari_root / "idrl" / "pendulum-v1-d2-random-v0").exists()
    if sig != signal.SIGKILL:
        assert proc.returncode == 130 and "Traceback" not in err
        assert not list((minari_root / "idrl").glob(".idrl-tmp-*"))  # cleaned up
    from idrl.data.catalog import list_datasets

    assert list_datasets() == []


def test_console_script_exit_code() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "idrl_cli.main", "collect", "--delay", "-3"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "delay" in proc.stderr
    torch.set_num_threads(1)
