"""Bad input to the training commands: one line, exit code 2, no run folder left behind."""

from __future__ import annotations

import json
import os
import socket
import subprocess
from pathlib import Path

import pytest
from helpers import collect_both
from idrl_cli.main import main
from test_collect import refused

from idrl.data.loader import load_dataset
from idrl.data.manifest import content_checksum
from idrl.fileutil import OWNER


@pytest.fixture
def dataset() -> str:
    _, path = collect_both("InvertedPendulum-v4", 2, 3, dataset_id="test/cli-train-v0")
    return str(path)


@pytest.mark.parametrize(
    "args, match",
    [
        (["--steps", "0"], "--steps must be a positive integer"),
        (["--eval-every", "0"], "--eval-every must be a positive integer"),
        (["--n-traj", "0"], "--n-traj must be between 1 and 3"),
        (["--n-traj", "4", "--algo", "dac"], "--n-traj must be between 1 and 3"),
        (["--n-traj", "4", "--algo", "airl"], "--n-traj must be between 1 and 3"),
        (["--n-traj", "4", "--algo", "bc"], "--n-traj must be between 1 and 3"),
        (["--aux-delay", "5"], "--aux-delay must lie in"),
        (["--device", "tpu"], "--device must be"),
        (["--threads", "0"], "--threads must be at least 1"),
        (["--threads", "0", "--algo", "bc"], "--threads must be at least 1"),
        (["--resume"], "nothing to resume"),
    ],
)
def test_bad_train_input(capsys, dataset: str, tmp_path: Path, args: list[str], match: str) -> None:
    out = tmp_path / "run"
    refused(capsys, "train", "--dataset", dataset, "--out", str(out), "--quiet", *args, match=match)
    assert not out.exists()


def test_missing_inputs(capsys, tmp_path: Path) -> None:
    refused(capsys, "train", "--dataset", "idrl/never-made-v0", match="no dataset idrl/never-made-v0")
    refused(capsys, "eval", "--policy", str(tmp_path / "nothing"), match="no policy at")
    refused(capsys, "expert", "train", "--delay", "-2", match="non-negative integer")
    root = tmp_path / "experts"
    for args, match in (
        (["--steps", "0"], "--steps must be a positive integer"),  # the VDPO budget, before the teacher
        (["--teacher-steps", "0"], "--steps must be a positive integer"),
        (["--threads", "0"], "--threads must be at least 1"),
    ):
        refused(capsys, "expert", "train", "--delay", "2", "--root", str(root), *args, match=match)
    assert not root.exists()
    (tmp_path / "run").mkdir()
    refused(
        capsys,
        "expert",
        "ship",
        str(tmp_path / "run"),
        "--teacher",
        str(tmp_path / "run"),
        match="no finished run",
    )
    refused(capsys, "datasets", "make", "idrl/not-standard-v0", match="not a standard dataset")
    refused(capsys, "results", "snapshot", str(tmp_path / "run"), match="not a training run folder")
    refused(capsys, "collect", "--threads", "0", match="--threads must be at least 1")
    (tmp_path / "empty").mkdir()
    outputs = [
        "--out",
        str(tmp_path / "r.md"),
        "--latex",
        str(tmp_path / "r.tex"),
        "--figures",
        str(tmp_path / "f"),
    ]
    refused(capsys, "report", str(tmp_path / "empty"), *outputs, match="holds no filed runs")
    assert not (tmp_path / "r.md").exists() and not (tmp_path / "r.tex").exists()


def test_train_then_eval(capsys, dataset: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = main(
        ["train", "--dataset", dataset, "--out", str(out), "--steps", "300", "--eval-every", "300", "--quiet"]
    )
    assert code == 0 and (out / "policy" / "policy.json").exists() and (out / "config.json").exists()
    # which demonstrations it learnt from: the content checksum, not just the id
    result = json.loads((out / "result.json").read_text())
    assert result["dataset_checksum"] == content_checksum(load_dataset(dataset))
    code = main(["eval", "--policy", str(out / "policy"), "--episodes", "2"])
    assert code == 0 and "idrl InvertedPendulum-v4 D=2: return" in capsys.readouterr().out


def test_a_folder_in_use_is_refused_and_a_stale_claim_taken_over(
    capsys, dataset: str, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    owner = out / OWNER
    with subprocess.Popen(["sleep", "60"]) as other:  # a live process on this host holds the folder
        owner.write_text(f"{socket.gethostname()} {other.pid}")
        refused(
            capsys,
            "train",
            "--dataset",
            dataset,
            "--out",
            str(out),
            "--quiet",
            match=f"in use by process {other.pid}",
        )
        assert sorted(p.name for p in out.iterdir()) == [OWNER]  # no config.json written beside it
        other.kill()
    # the holder has ended: its claim is stale, taken over, and released when the run ends
    code = main(
        ["train", "--dataset", dataset, "--out", str(out), "--steps", "100", "--eval-every", "100", "--quiet"]
    )
    assert code == 0 and (out / "result.json").exists() and not owner.exists()
    code = main(
        [
            "train",
            "--algo",
            "bc",
            "--dataset",
            dataset,
            "--out",
            str(tmp_path / "bc"),
            "--steps",
            "50",
            "--quiet",
        ]
    )
    assert code == 0 and not (tmp_path / "bc" / OWNER).exists()
    bc_result = json.loads((tmp_path / "bc" / "result.json").read_text())
    assert bc_result["dataset_checksum"] == content_checksum(load_dataset(dataset))


def test_claims_of_other_hosts_hold_and_release_keeps_others_claims(tmp_path: Path) -> None:
    from idrl.errors import IdrlError
    from idrl.fileutil import claim, release

    folder = tmp_path / "run"
    claim(folder)
    claim(folder)  # this process's own claim: kept, no error
    assert (folder / OWNER).read_text() == f"{socket.gethostname()} {os.getpid()}"
    release(folder)
    assert not (folder / OWNER).exists()
    (folder / OWNER).write_text("another-host 1")  # cannot be checked from here: held
    with pytest.raises(IdrlError, match="in use by process 1 on another-host"):
        claim(folder)
    release(folder)
    assert (folder / OWNER).read_text() == "another-host 1"  # not ours to drop
