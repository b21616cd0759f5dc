"""The Hub commands end to end against a loopback Hub (tests/hub_server.py) driven by the real client.

Round trips (dataset and expert), Minari's own remote on what idrl pushed, `hf://` references,
offline use of the cache, and every failure of the issue: no network, a bad or missing token, a
missing repository, an interrupted push or pull, a corrupted download. The real Hub is exercised
only by the opt-in test at the end.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import collect_both
from hub_server import TOKEN, HubServer
from huggingface_hub import constants
from idrl_cli.main import main

from idrl.data.loader import load_dataset
from idrl.data.manifest import content_checksum

DATASET = "idrl/invertedpendulum-v4-d2-zeros-v0"
REPO = "alice/idrl"


@pytest.fixture
def hub(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A fresh loopback Hub, the client pointed at it with a valid token and a private cache."""
    with HubServer() as server:
        monkeypatch.setenv("HF_ENDPOINT", server.endpoint)
        monkeypatch.setenv("HF_TOKEN", TOKEN)
        monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf-cache"))
        monkeypatch.setattr(constants, "HF_TOKEN_PATH", str(tmp_path / "no-saved-token"))
        yield server


@pytest.fixture
def dataset(minari_root: Path) -> Path:
    _, path = collect_both("InvertedPendulum-v4", 2, 4, dataset_id=DATASET)
    return path


def cli(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    """The one line a failure prints (transfer progress bars aside)."""
    lines = [ln for ln in err.splitlines() if ln.strip() and "%|" not in ln]
    assert len(lines) == 1 and lines[0].startswith("idrl: error:") and "Traceback" not in err, err
    return lines[0]


def subprocess_env(server_endpoint: str, tmp_path: Path, **extra: str) -> dict[str, str]:
    return {
        **os.environ, "HF_ENDPOINT": server_endpoint, "HF_TOKEN": TOKEN, "HF_HUB_CACHE": str(tmp_path / "hf-cache"),
        "HF_TOKEN_PATH": str(tmp_path / "no-saved-token"), **extra,
    }  # fmt: skip


def idrl_process(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "idrl_cli.main", *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def test_push_pull_round_trip(capsys, hub: HubServer, dataset: Path, tmp_path: Path) -> None:
    code, out, err = cli(capsys, "hub", "push", DATASET, "--repo-id", REPO)
    assert code == 0 and "commit" in out, err
    repo = hub.hub.repos["dataset", REPO]
    files = repo.commits[repo.refs["main"]]
    rest = DATASET.split("/")[1]
    assert {f"{rest}/data/main_data.hdf5", f"{rest}/data/metadata.json", f"{rest}/idrl-hub.json"} <= set(
        files
    )
    assert json.loads(files["namespace_metadata.json"])["datasets"] == [DATASET]
    card = files["README.md"].decode()
    front = card.split("---\n")[1]
    assert (
        "license: cc-by-4.0" in front
        and "- delayed-rl" in front
        and "- minari" in front
        and "- delay-2" in front
    )
    assert f"| `{DATASET}` | InvertedPendulum-v4 | 2 | 4 |" in card and "minari download" in card

    assert "already there" in cli(capsys, "hub", "push", DATASET, "--repo-id", REPO)[1]  # nothing new
    assert len(repo.commits) == 2  # the repository's first commit, and ours

    pulled_root = tmp_path / "pulled"
    code, out, err = cli(capsys, "hub", "pull", REPO, "--root", str(pulled_root))
    assert code == 0 and f"pulled: {DATASET}" in out, err
    original, copy = load_dataset(DATASET), load_dataset(DATASET, root=pulled_root)
    for name in (
        "observations",
        "actions",
        "rewards",
        "terminations",
        "truncations",
        "pre_actions",
        "lengths",
    ):
        assert np.array_equal(getattr(original, name), getattr(copy, name))
    assert np.array_equal(original.oracle_states(), copy.oracle_states())
    meta = [(p / "data" / "metadata.json").read_text() for p in (original.path, copy.path)]
    assert meta[0] == meta[1]  # the same metadata, byte for byte
    assert "already here" in cli(capsys, "hub", "pull", f"{REPO}/{rest}", "--root", str(pulled_root))[1]

    whole_repo = load_dataset(f"hf://{REPO}", root=tmp_path / "via-hf")  # ORG/NAME holding one dataset
    assert content_checksum(whole_repo) == content_checksum(original)

    os.environ["MINARI_DATASETS_PATH"] = str(pulled_root)  # restored by the autouse fixture
    import minari

    assert minari.load_dataset(DATASET).total_steps == original.num_steps


def test_minari_remote_reads_what_idrl_pushed(hub: HubServer, dataset: Path, tmp_path: Path) -> None:
    """Minari's own Hugging Face remote downloads the pushed dataset (in a process of its own)."""
    from idrl.hub.datasets import push_dataset

    push_dataset(DATASET, REPO)
    root = tmp_path / "minari-own"
    script = (
        f"import minari; minari.download_dataset({DATASET!r}); "
        f"print(minari.load_dataset({DATASET!r}).total_episodes)"
    )
    env = subprocess_env(hub.endpoint, tmp_path, MINARI_REMOTE="hf://alice", MINARI_DATASETS_PATH=str(root))
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and proc.stdout.strip().endswith("4"), proc.stderr
    assert content_checksum(load_dataset(DATASET, root=root)) == content_checksum(load_dataset(DATASET))


def test_hf_reference_pulls_on_demand_then_serves_offline(
    hub: HubServer, dataset: Path, tmp_path: Path
) -> None:
    from idrl.hub.datasets import push_dataset

    push_dataset(DATASET, REPO)
    ref = f"hf://{REPO}/{DATASET.split('/')[1]}"
    fresh_root = tmp_path / "fresh"
    env = subprocess_env(hub.endpoint, tmp_path, MINARI_DATASETS_PATH=str(fresh_root))
    out = tmp_path / "run"
    train = ["train", "--dataset", ref, "--algo", "bc", "--steps", "20", "--out", str(out), "--quiet"]
    proc = subprocess.run(
        [sys.executable, "-m", "idrl_cli.main", *train], env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0 and (fresh_root / DATASET / "data" / "main_data.hdf5").exists(), proc.stderr
    assert json.loads((out / "config.json").read_text())["dataset"] == ref  # repeatable from the folder

    # Offline, with a new local root: served from the Hugging Face cache alone
    offline = {**env, "HF_HUB_OFFLINE": "1", "MINARI_DATASETS_PATH": str(tmp_path / "offline")}
    proc = subprocess.run([sys.executable, "-m", "idrl_cli.main", "datasets", "check", ref], env=offline,
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0 and "episodes     4" in proc.stdout, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "idrl_cli.main", "hub", "pull", "alice/never-pulled"],
                          env=offline, capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2 and "HF_HUB_OFFLINE" in error_line(proc.stderr)


def test_failures_are_one_line_and_touch_nothing(
    capsys, hub: HubServer, dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = content_checksum(load_dataset(DATASET))
    pulled = tmp_path / "pulled"
    cases = [
        (["hub", "push", DATASET, "--repo-id", "alice/other"], "pass --repo-id alice/idrl"),
        (["hub", "push", DATASET, "--repo-id", "not a repo"], "bad --repo-id"),
        (["hub", "push", "idrl/never-made-v0", "--repo-id", REPO], "no dataset idrl/never-made-v0"),
        (["hub", "pull", "alice/missing", "--root", str(pulled)], "no repository alice/missing"),
        (["hub", "pull", "alice", "--root", str(pulled)], "bad Hub reference"),
        (["hub", "pull-expert", "alice/missing"], "no repository alice/missing"),
        (["hub", "push-expert", str(tmp_path), "--repo-id", "alice/x"], "is not an expert folder"),
    ]
    for args, match in cases:
        code, _, err = cli(capsys, *args)
        assert code == 2 and match in error_line(err), (args, err)

    monkeypatch.setenv("HF_TOKEN", "hf_wrong")
    code, _, err = cli(capsys, "hub", "push", DATASET, "--repo-id", REPO)
    assert code == 2 and "refused the token (401)" in error_line(err)
    monkeypatch.delenv("HF_TOKEN")
    code, _, err = cli(capsys, "hub", "push", DATASET, "--repo-id", REPO)
    assert code == 2 and "no Hugging Face token" in error_line(err)

    monkeypatch.setenv("HF_TOKEN", TOKEN)
    monkeypatch.setenv("HF_ENDPOINT", "http://127.0.0.1:9")  # nothing listens there: no network
    for args in (["hub", "push", DATASET, "--repo-id", REPO], ["hub", "pull", REPO, "--root", str(pulled)]):
        started = time.perf_counter()
        code, _, err = cli(capsys, *args)
        assert code == 2 and "cannot reach the Hub" in error_line(err)
        assert time.perf_counter() - started < 30
    assert ("dataset", REPO) not in hub.hub.repos and not pulled.exists()
    assert content_checksum(load_dataset(DATASET)) == before


def test_corrupted_download_is_refused(capsys, hub: HubServer, dataset: Path, tmp_path: Path) -> None:
    from idrl.hub.datasets import push_dataset

    push_dataset(DATASET, REPO)
    repo = hub.hub.repos["dataset", REPO]
    files = repo.commits[repo.refs["main"]]
    path = f"{DATASET.split('/')[1]}/data/main_data.hdf5"
    files[path] = files[path][:-1] + bytes([files[path][-1] ^ 1])  # one bit flipped on the server
    code, _, err = cli(capsys, "hub", "pull", REPO, "--root", str(tmp_path / "pulled"))
    assert code == 2 and "fails its sha256 check" in error_line(err)
    assert not (tmp_path / "pulled" / DATASET).exists()
    assert not list((tmp_path / "pulled").glob("**/.idrl-tmp-*"))


@pytest.mark.parametrize("direction", ["push", "pull"])
def test_interrupted_transfer_leaves_both_sides_as_they_were(
    hub: HubServer, dataset: Path, tmp_path: Path, direction: str
) -> None:
    """A real process stopped (Ctrl-C) while its request hangs: no commit, no half-registered dataset."""
    from idrl.hub.datasets import push_dataset

    before = content_checksum(load_dataset(DATASET))
    pulled = tmp_path / "pulled"
    if direction == "pull":
        push_dataset(DATASET, REPO)
        hub.hub.faults[r"GET /datasets/.*/main_data\.hdf5$"] = "hang"
        args = ["hub", "pull", REPO, "--root", str(pulled)]
    else:
        hub.hub.faults[r"POST /api/datasets/.*/commit/"] = "hang"
        args = ["hub", "push", DATASET, "--repo-id", REPO]
    env = subprocess_env(hub.endpoint, tmp_path, MINARI_DATASETS_PATH=os.environ["MINARI_DATASETS_PATH"])
    proc = idrl_process(args, env)
    deadline = time.time() + 60
    wanted = "main_data.hdf5" if direction == "pull" else "/commit/"
    while not any(wanted in r and (direction == "push" or r.startswith("GET")) for r in hub.hub.requests):
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err, err
    repo = hub.hub.repos["dataset", REPO]
    if direction == "push":
        assert not any(
            p.endswith("main_data.hdf5") for p in repo.commits[repo.refs["main"]]
        )  # no commit landed
    else:
        assert not (pulled / DATASET).exists() and not list(pulled.glob("**/.idrl-tmp-*"))
    assert content_checksum(load_dataset(DATASET)) == before


def test_expert_round_trip(capsys, hub: HubServer, tmp_path: Path) -> None:
    from idrl.experts.zoo import ZOO
    from idrl.policy import load_policy

    code, out, err = cli(capsys, "hub", "push-expert", "invertedpendulum-v4-d5", "--repo-id", "alice/ip-d5")
    assert code == 0 and "commit" in out, err
    repo = hub.hub.repos["model", "alice/ip-d5"]
    files = repo.commits[repo.refs["main"]]
    card = files["README.md"].decode()
    assert "model-index" in card and "mean_reward" in card and "library_name: idrl" in card
    assert (
        "already there"
        in cli(capsys, "hub", "push-expert", "invertedpendulum-v4-d5", "--repo-id", "alice/ip-d5")[1]
    )

    out_dir = tmp_path / "expert"
    code, out, err = cli(capsys, "hub", "pull-expert", "alice/ip-d5", "--out", str(out_dir))
    assert code == 0 and "pulled" in out, err
    shipped, pulled = load_policy(ZOO / "invertedpendulum-v4-d5"), load_policy(out_dir)
    assert shipped.checkpoint_hash == pulled.checkpoint_hash and shipped.spec == pulled.spec
    assert (out_dir / "card.json").read_text() == (ZOO / "invertedpendulum-v4-d5" / "card.json").read_text()


@pytest.mark.skipif(
    not (os.environ.get("IDRL_REAL_HUB_REPO") and os.environ.get("HF_TOKEN")),
    reason="opt-in: set IDRL_REAL_HUB_REPO=ORG/idrl-test (its name is the dataset namespace) and HF_TOKEN",
)
def test_real_hub_round_trip(capsys, tmp_path: Path) -> None:
    """Against huggingface.co itself: push a tiny dataset privately, pull it back, compare."""
    repo = os.environ["IDRL_REAL_HUB_REPO"]
    dataset_id = f"{repo.split('/')[1]}/invertedpendulum-v4-d2-zeros-v{int(time.time())}"
    collect_both("InvertedPendulum-v4", 2, 4, dataset_id=dataset_id)
    assert cli(capsys, "hub", "push", dataset_id, "--repo-id", repo, "--private")[0] == 0
    assert (
        cli(capsys, "hub", "pull", f"{repo}/{dataset_id.split('/')[1]}", "--root", str(tmp_path / "p"))[0]
        == 0
    )
    assert content_checksum(load_dataset(dataset_id)) == content_checksum(
        load_dataset(dataset_id, tmp_path / "p")
    )
