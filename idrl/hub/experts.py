"""Push shipped delayed experts to the Hub as model repositories and pull them back as policy folders.

An expert repository holds the policy folder as the zoo ships it (``policy.json``,
``model.safetensors``, ``card.json``), ``idrl-hub.json`` (sha256 of each file) and a model card
rendered from card.json. A pull verifies the checksums and that the policy loads, then moves the
folder into ``$IDRL_HOME/experts/ORG/NAME`` (default ``~/.idrl``), where `idrl collect --policy`,
`idrl eval --policy` and `idrl.load_policy` take it.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from huggingface_hub import CommitOperationAdd

from idrl.errors import IdrlError
from idrl.experts.zoo import CARD_FILE, ZOO, list_experts
from idrl.fileutil import atomic_dir
from idrl.hub.cards import expert_card
from idrl.hub.client import (
    HUB_FILE,
    Pushed,
    RepoRef,
    check_repo_id,
    client,
    fetch,
    hub_errors,
    open_branch,
    sha256_file,
)
from idrl.policy import SPEC_FILE, WEIGHTS_FILE, load_policy

EXPERT_FILES = (SPEC_FILE, WEIGHTS_FILE, CARD_FILE)
REPO_TYPE = "model"


def experts_home() -> Path:
    return Path(os.environ.get("IDRL_HOME", "~/.idrl")).expanduser() / "experts"


def _expert_folder(expert: str | Path) -> Path:
    """A policy folder with its card, or the zoo key of a shipped expert (as `idrl expert list` shows)."""
    folder = Path(expert).expanduser()
    if not folder.exists() and (ZOO / str(expert)).is_dir():
        folder = ZOO / str(expert)
    missing = [f for f in EXPERT_FILES if not (folder / f).is_file()]
    if missing:
        shipped = ", ".join(e.path.name for e in list_experts())
        raise IdrlError(
            f"{expert} is not an expert folder (missing {', '.join(missing)}): give a shipped expert ({shipped}) "
            "or a folder written by `idrl expert ship`"
        )
    return folder


def push_expert(
    expert: str | Path,
    repo_id: str,
    private: bool = False,
    revision: str | None = None,
    license_id: str = "mit",
) -> Pushed:
    """Upload a shipped expert (policy, weights, card) with a model card, in one commit."""
    check_repo_id(repo_id)
    folder = _expert_folder(expert)
    load_policy(folder)  # refuse to share what does not load
    card = json.loads((folder / CARD_FILE).read_text())
    record = {"files": {f: sha256_file(folder / f) for f in EXPERT_FILES}, "card": CARD_FILE}
    api = client(write=True)
    with hub_errors("push-expert", repo_id, revision):
        branch, head, files = open_branch(api, repo_id, REPO_TYPE, private, revision)
        url = f"{api.endpoint}/{repo_id}"
        if HUB_FILE in files:
            path = api.hf_hub_download(repo_id, HUB_FILE, repo_type=REPO_TYPE, revision=head)
            if json.loads(Path(path).read_text())["files"] == record["files"]:
                return Pushed(str(expert), repo_id, None, url)
        operations = [
            *(CommitOperationAdd(f, str(folder / f)) for f in EXPERT_FILES),
            CommitOperationAdd(HUB_FILE, json.dumps(record, indent=2).encode()),
            CommitOperationAdd("README.md", expert_card(repo_id, card, license_id).encode()),
        ]
        info = api.create_commit(
            repo_id, operations, commit_message=f"{card['env_id']} D={card['delay']} expert (idrl hub push-expert)",
            repo_type=REPO_TYPE, revision=branch, parent_commit=head,
        )  # fmt: skip
    return Pushed(str(expert), repo_id, info.oid, url)


def pull_expert(ref: str, revision: str | None = None, out: str | Path | None = None) -> tuple[Path, bool]:
    """Download an expert repository into a local policy folder; (folder, whether it was new)."""
    hub = RepoRef.parse(ref)
    target = Path(out).expanduser() if out else experts_home() / hub.repo_id
    api = client()
    with hub_errors("pull-expert", hub.repo_id, revision):
        snapshot = fetch(api, hub.repo_id, REPO_TYPE, revision, [*EXPERT_FILES, HUB_FILE])
    if not (snapshot / HUB_FILE).is_file():
        raise IdrlError(f"pull-expert: {hub.repo_id} holds no expert pushed by idrl (no {HUB_FILE})")
    files = json.loads((snapshot / HUB_FILE).read_text())["files"]
    for name, expected in files.items():
        if not (snapshot / name).is_file() or sha256_file(snapshot / name) != expected:
            raise IdrlError(f"pull-expert: {name} from {hub.repo_id} fails its sha256 check; pull again")
    if target.exists():
        if all((target / n).is_file() and sha256_file(target / n) == h for n, h in files.items()):
            return target, False
        raise IdrlError(f"pull-expert: {target} already holds another policy; move it away or pass --out")
    with atomic_dir(target) as tmp:
        for name in files:
            shutil.copyfile(snapshot / name, tmp / name)
        load_policy(tmp)
    return target, True
