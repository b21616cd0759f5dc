"""The one door to the Hugging Face Hub: the client, the token, references, and errors as one line.

Everything goes through `huggingface_hub` (the real client; tests point it at a loopback server
with ``HF_ENDPOINT``). The endpoint is read when a command runs; the token comes from the usual
sources (``HF_TOKEN``, the saved `hf auth login`). Each dataset or expert carries an
``idrl-hub.json`` written at push: file checksums, verified at pull, and its summary for the card.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx2
from huggingface_hub import HfApi, constants, get_token
from huggingface_hub.errors import (
    HfHubHTTPError,
    LocalEntryNotFoundError,
    OfflineModeIsEnabled,
    RemoteEntryNotFoundError,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)
from huggingface_hub.utils import filter_repo_objects
from tqdm import tqdm

from idrl.errors import IdrlError

HUB_FILE = "idrl-hub.json"
HF_SCHEME = "hf://"
_REPO_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*/[A-Za-z0-9][A-Za-z0-9_.-]*$")


def endpoint() -> str:
    return os.environ.get("HF_ENDPOINT", constants.ENDPOINT).rstrip("/")


def client(write: bool = False) -> HfApi:
    """A client on the current endpoint; for writes a token is required up front."""
    token = get_token()
    if write and not token:
        raise IdrlError(
            "no Hugging Face token: set HF_TOKEN to a token with write access, or run `hf auth login`"
        )
    return HfApi(endpoint=endpoint(), token=token)


@dataclass(frozen=True)
class Pushed:
    """What a push did: `commit` None when the Hub already held the very same files."""

    what: str
    repo_id: str
    commit: str | None
    url: str


def open_branch(
    api: HfApi, repo_id: str, repo_type: str, private: bool, revision: str | None
) -> tuple[str, str, set[str]]:
    """Create the repository (and the branch) where missing; return the branch, its head and its files."""
    branch = revision or "main"
    api.create_repo(repo_id, repo_type=repo_type, private=private, exist_ok=True)
    if branch != "main":
        api.create_branch(repo_id, branch=branch, repo_type=repo_type, exist_ok=True)
    head = api.repo_info(repo_id, repo_type=repo_type, revision=branch).sha
    return branch, head, set(api.list_repo_files(repo_id, repo_type=repo_type, revision=head))


@dataclass(frozen=True)
class RepoRef:
    """ORG/NAME, with an optional path inside the repository (ORG/NAME/sub/name-vN)."""

    repo_id: str
    path: str | None = None

    @staticmethod
    def parse(ref: str) -> RepoRef:
        body = ref.removeprefix(HF_SCHEME).strip("/")
        parts = body.split("/")
        repo_id = "/".join(parts[:2])
        if len(parts) < 2 or not _REPO_RE.match(repo_id):
            raise IdrlError(f"bad Hub reference {ref!r}: use ORG/NAME or ORG/NAME/<dataset-name-vN>")
        return RepoRef(repo_id, "/".join(parts[2:]) or None)


def check_repo_id(repo_id: str) -> str:
    if not _REPO_RE.match(repo_id):
        raise IdrlError(f"bad --repo-id {repo_id!r}: use ORG/NAME, for example alice/idrl")
    return repo_id


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def offline() -> bool:
    return (
        os.environ.get("HF_HUB_OFFLINE", "").upper() in ("1", "ON", "YES", "TRUE") or constants.HF_HUB_OFFLINE
    )


def fetch(api: HfApi, repo_id: str, repo_type: str, revision: str | None, patterns: list[str]) -> Path:
    """Download the files matching `patterns` into the Hugging Face cache; return the snapshot folder.

    One file at a time in this thread (the client's own `snapshot_download` uses a thread pool that
    a Ctrl-C cannot stop while a transfer stalls). Offline, the cached snapshot is served as it is;
    the caller's checksums then tell whether it is complete.
    """
    if offline():
        return Path(api.snapshot_download(repo_id, repo_type=repo_type, revision=revision,
                                          allow_patterns=patterns, local_files_only=True))  # fmt: skip
    info = api.repo_info(repo_id, repo_type=repo_type, revision=revision)
    names = list(filter_repo_objects([s.rfilename for s in info.siblings or []], allow_patterns=patterns))
    snapshot = None
    for name in tqdm(names, desc=f"pull {repo_id}", unit="file", disable=len(names) < 2):
        path = Path(api.hf_hub_download(repo_id, name, repo_type=repo_type, revision=revision or "main"))
        snapshot = path.parents[len(Path(name).parts) - 1]
    if snapshot is None:
        raise IdrlError(
            f"pull: {repo_id} has no files matching {', '.join(patterns)}; was it pushed by idrl?"
        )
    return snapshot


@contextlib.contextmanager
def hub_errors(action: str, repo_id: str, revision: str | None = None) -> Iterator[None]:
    """Turn the client's exceptions into one `IdrlError` line that names the problem and the fix."""
    where = f"{repo_id} on {endpoint()}"
    try:
        yield
    except RevisionNotFoundError:
        raise IdrlError(f"{action}: {where} has no revision {revision!r}; check --revision") from None
    except RepositoryNotFoundError:
        raise IdrlError(
            f"{action}: no repository {where} (or it is private and your token cannot see it): "
            "check the id, or set HF_TOKEN / run `hf auth login`"
        ) from None
    except (OfflineModeIsEnabled, LocalEntryNotFoundError) as err:
        cause = err.__cause__ or err.__context__
        if offline() or isinstance(cause, OfflineModeIsEnabled):
            raise IdrlError(
                f"{action}: HF_HUB_OFFLINE is set and {repo_id} is not in the local cache: pull it once online"
            ) from None
        raise IdrlError(
            f"{action}: cannot reach the Hub at {endpoint()} ({type(cause or err).__name__}): "
            "check the network or HF_ENDPOINT"
        ) from None
    except RemoteEntryNotFoundError:
        raise IdrlError(
            f"{action}: {where} lacks a file idrl needs: was it pushed with `idrl hub push`?"
        ) from None
    except HfHubHTTPError as err:
        status = err.response.status_code if err.response is not None else None
        if status in (401, 403):
            raise IdrlError(
                f"{action}: the Hub refused the token ({status}) for {where}: set HF_TOKEN to a valid token "
                "with write access to it, or run `hf auth login`"
            ) from None
        if status == 412:
            raise IdrlError(f"{action}: {where} changed during the push; run the command again") from None
        raise IdrlError(
            f"{action}: the Hub answered {status} for {where}: {str(err).splitlines()[0]}"
        ) from None
    except (httpx2.TransportError, ConnectionError) as err:
        raise IdrlError(
            f"{action}: cannot reach the Hub at {endpoint()} ({type(err).__name__}): check the network or HF_ENDPOINT"
        ) from None
