"""Push datasets to the Hub and pull them back, laid out so that Minari's own remote reads them too.

Minari's Hugging Face remote maps the dataset ``ns/sub/name-vN`` on ``hf://ORG`` to the dataset
repository ``ORG/ns``, folder ``sub/name-vN/data/``, listed in the repository's
``namespace_metadata.json``. idrl keeps that layout, so a dataset goes to a repository named after
its namespace. A push is one commit (files, checksums, listing, card together): an interrupted
push leaves the repository as it was. A pull downloads into the Hugging Face cache (so that
``HF_HUB_OFFLINE=1`` serves it again), verifies the checksums, and only then moves a complete copy
into the local dataset root.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from huggingface_hub import CommitOperationAdd

from idrl.data.format import check_dataset_id
from idrl.data.loader import MAIN_FILE, METADATA_FILE, load_dataset, read_metadata, resolve_dataset
from idrl.data.manifest import content_checksum
from idrl.data.writer import dataset_root, register_namespace
from idrl.errors import IdrlError
from idrl.fileutil import atomic_dir
from idrl.hub.cards import dataset_card, dataset_summary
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

NAMESPACE_FILE = "namespace_metadata.json"
CARD_FILE = "README.md"
DATA_FILES = (MAIN_FILE, METADATA_FILE)
REPO_TYPE = "dataset"


def _split(dataset_id: str) -> tuple[str, str]:
    """(repository name, path inside it): Minari's mapping of ids to repositories."""
    namespace, rest = dataset_id.split("/", 1)
    return namespace, rest


def push_dataset(
    ref: str | Path,
    repo_id: str,
    private: bool = False,
    revision: str | None = None,
    license_id: str = "cc-by-4.0",
    root: str | Path | None = None,
) -> Pushed:
    """Upload a local dataset (id or path) to the dataset repository `repo_id` in one commit."""
    check_repo_id(repo_id)
    folder, name = resolve_dataset(ref, root)
    raw, meta = read_metadata(folder, name)
    dataset_id = check_dataset_id(str(raw.get("dataset_id", name)))
    namespace, rest = _split(dataset_id)
    org, repo_name = repo_id.split("/")
    if repo_name != namespace:
        raise IdrlError(
            f"{dataset_id} goes to a repository named after its namespace, so that Minari's remote finds it: "
            f"pass --repo-id {org}/{namespace}"
        )
    data = load_dataset(folder)  # validates the whole dataset before anything leaves the machine
    record = {
        "dataset_id": dataset_id,
        "content_checksum": content_checksum(data),
        "files": {f"data/{f}": sha256_file(folder / "data" / f) for f in DATA_FILES},
        "summary": dataset_summary(dataset_id, meta),
    }
    api = client(write=True)
    with hub_errors("push", repo_id, revision):
        branch, head, files = open_branch(api, repo_id, REPO_TYPE, private, revision)
        records = {
            path: json.loads(Path(api.hf_hub_download(repo_id, path, repo_type=REPO_TYPE, revision=head)).read_text())
            for path in sorted(files) if path.endswith(f"/{HUB_FILE}")
        }  # fmt: skip
        own = f"{rest}/{HUB_FILE}"
        url = f"{api.endpoint}/datasets/{repo_id}"
        if own in records:
            if records[own]["content_checksum"] == record["content_checksum"]:
                return Pushed(dataset_id, repo_id, None, url)
            raise IdrlError(
                f"{repo_id} already holds a different {dataset_id}: bump its version (-vN) with `idrl collect --dataset-id`"
            )
        if any(p.startswith(f"{rest}/") for p in files):
            raise IdrlError(
                f"{repo_id} already has files under {rest}/ that idrl did not push: choose another id"
            )
        listing = {"datasets": []}
        if NAMESPACE_FILE in files:
            path = api.hf_hub_download(repo_id, NAMESPACE_FILE, repo_type=REPO_TYPE, revision=head)
            listing = json.loads(Path(path).read_text())
        listing["datasets"] = sorted({*listing.get("datasets", []), dataset_id})
        rows = [r["summary"] for r in records.values()] + [record["summary"]]
        operations = [
            *(CommitOperationAdd(f"{rest}/data/{f}", str(folder / "data" / f)) for f in DATA_FILES),
            CommitOperationAdd(own, json.dumps(record, indent=2).encode()),
            CommitOperationAdd(NAMESPACE_FILE, json.dumps(listing, indent=2).encode()),
            CommitOperationAdd(CARD_FILE, dataset_card(repo_id, rows, license_id).encode()),
        ]
        info = api.create_commit(
            repo_id, operations, commit_message=f"Add {dataset_id} (idrl hub push)", repo_type=REPO_TYPE,
            revision=branch, parent_commit=head,
        )  # fmt: skip
    return Pushed(dataset_id, repo_id, info.oid, url)


@dataclass(frozen=True)
class PullResult:
    dataset_id: str
    path: Path
    fresh: bool  # False: an identical copy was already in the local root


def pull_dataset(ref: str, revision: str | None = None, root: str | Path | None = None) -> list[PullResult]:
    """Download ORG/NAME (every dataset it lists) or ORG/NAME/<name-vN> into the local dataset root."""
    hub = RepoRef.parse(ref)
    api = client()
    with hub_errors("pull", hub.repo_id, revision):
        patterns = [f"{hub.path}/*"] if hub.path else [f"*/{HUB_FILE}"]
        snapshot = fetch(api, hub.repo_id, REPO_TYPE, revision, patterns)
        records = sorted(snapshot.glob(f"**/{HUB_FILE}"))
        if not records:
            what = f"no dataset {hub.path}" if hub.path else "no dataset pushed by idrl"
            raise IdrlError(f"pull: {hub.repo_id} holds {what}; see its files on the Hub")
        rests = [r.parent.relative_to(snapshot).as_posix() for r in records]
        if not hub.path:  # now the data files of every dataset listed
            snapshot = fetch(api, hub.repo_id, REPO_TYPE, revision, [f"{r}/*" for r in rests])
    return [_install(snapshot, rest, hub.repo_id, root) for rest in rests]


def _install(snapshot: Path, rest: str, repo_id: str, root: str | Path | None) -> PullResult:
    """Verify a downloaded dataset against its record and move a complete copy into the root."""
    source = snapshot / rest
    record = json.loads((source / HUB_FILE).read_text())
    dataset_id = check_dataset_id(record["dataset_id"])
    if dataset_id != f"{repo_id.split('/')[1]}/{rest}":
        raise IdrlError(
            f"pull: {repo_id}/{rest} records the dataset id {dataset_id}; it was not pushed by idrl"
        )
    for rel, expected in record["files"].items():
        if not (source / rel).is_file() or sha256_file(source / rel) != expected:
            raise IdrlError(f"pull: {rel} of {dataset_id} from {repo_id} fails its sha256 check; pull again")
    base = dataset_root(root)
    target = base / dataset_id
    if target.exists():
        if content_checksum(load_dataset(target)) == record["content_checksum"]:
            return PullResult(dataset_id, target, fresh=False)
        raise IdrlError(
            f"pull: a different dataset {dataset_id} already exists at {target}; move it away or pull with --root"
        )
    register_namespace(dataset_id, base)
    with atomic_dir(target) as tmp:
        (tmp / "data").mkdir()
        for f in DATA_FILES:
            shutil.copyfile(source / "data" / f, tmp / "data" / f)
        if content_checksum(load_dataset(tmp)) != record["content_checksum"]:
            raise IdrlError(f"pull: the arrays of {dataset_id} differ from those pushed; pull again")
    return PullResult(dataset_id, target, fresh=True)


def resolve_hf(ref: str, root: str | Path | None = None) -> Path:
    """`hf://ORG/NAME[/name-vN]` as a local dataset folder, pulled on first use (cached after)."""
    pulled = pull_dataset(ref, root=root)
    if len(pulled) != 1:
        names = ", ".join(p.dataset_id.split("/", 1)[1] for p in pulled)
        raise IdrlError(f"{ref} holds several datasets ({names}): name one, as {ref.rstrip('/')}/<name-vN>")
    return pulled[0].path
