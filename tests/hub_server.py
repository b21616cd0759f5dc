"""A small in-memory Hugging Face Hub on loopback, for tests: the API calls idrl and Minari make, no more.

The real `huggingface_hub` client (and through it Minari's Hugging Face remote) talks to it via
``HF_ENDPOINT``. It keeps repositories (dataset and model), branches and commits in memory,
accepts uploads in the "regular" mode (file contents inside the commit request), checks bearer
tokens on writes and private reads, and answers errors with the Hub's ``X-Error-Code`` headers so
the client raises its usual exceptions. `faults` makes chosen requests hang or fail, to test
interrupted transfers. What it cannot show (LFS/Xet transfers, real auth, limits, card
validation) is listed in docs/hub.md.
"""

from __future__ import annotations

import base64
import hashlib
import json
import re
import threading
import time
import uuid
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, unquote, urlparse

TOKEN = "hf_test_token_for_the_loopback_hub"
USER = "tester"


def blob_id(content: bytes) -> str:
    """Git's blob sha1, which the Hub reports as a regular file's oid and ETag."""
    return hashlib.sha1(b"blob %d\0" % len(content) + content).hexdigest()


@dataclass
class Repo:
    private: bool
    commits: dict[str, dict[str, bytes]] = field(default_factory=dict)  # sha -> files
    refs: dict[str, str] = field(default_factory=dict)  # branch -> sha

    def resolve(self, revision: str) -> str | None:
        if revision in self.refs:
            return self.refs[revision]
        return revision if revision in self.commits else None


class Hub:
    """The state of the fake Hub; `faults` maps a request-path regex to "hang" or an HTTP status."""

    def __init__(self) -> None:
        self.repos: dict[tuple[str, str], Repo] = {}
        self.faults: dict[str, str | int] = {}
        self.lock = threading.Lock()
        self.requests: list[str] = []

    def create(self, kind: str, repo_id: str, private: bool) -> bool:
        with self.lock:
            if (kind, repo_id) in self.repos:
                return False
            sha = uuid.uuid4().hex + uuid.uuid4().hex[:8]
            self.repos[kind, repo_id] = Repo(private, {sha: {".gitattributes": b""}}, {"main": sha})
            return True


ROUTES = [
    ("GET", r"/api/whoami-v2", "whoami"),
    ("POST", r"/api/repos/create", "create_repo"),
    ("POST", r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)/preupload/(?P<rev>[^/]+)", "preupload"),
    ("POST", r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)/commit/(?P<rev>[^/]+)", "commit"),
    ("POST", r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)/branch/(?P<branch>[^/]+)", "branch"),
    ("GET", r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)/revision/(?P<rev>[^/]+)", "info"),
    (
        "GET",
        r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)/tree/(?P<rev>[^/]+)(?P<path>/.*)?",
        "tree",
    ),
    ("GET", r"/api/(?P<kind>datasets|models)/(?P<repo>[^/]+/[^/]+)", "info"),
    ("GET", r"/api/(?P<kind>datasets|models)", "list"),
    ("POST", r"/api/validate-yaml", "validate_yaml"),
    ("HEAD", r"/(?P<kind>datasets/)?(?P<repo>[^/]+/[^/]+)/resolve/(?P<rev>[^/]+)/(?P<path>.+)", "resolve"),
    ("GET", r"/(?P<kind>datasets/)?(?P<repo>[^/]+/[^/]+)/resolve/(?P<rev>[^/]+)/(?P<path>.+)", "resolve"),
]


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    hub: Hub

    def log_message(self, *args: object) -> None:  # quiet
        pass

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("HEAD")

    def do_POST(self) -> None:
        self._dispatch("POST")

    # --- plumbing -----------------------------------------------------------------------------
    def _dispatch(self, method: str) -> None:
        url = urlparse(self.path)
        path = unquote(url.path)
        length = int(self.headers.get("Content-Length") or 0)
        self.body = self.rfile.read(length) if length else b""
        self.query = parse_qs(url.query)
        self.hub.requests.append(f"{method} {path}")
        for pattern, fault in self.hub.faults.items():
            if re.search(pattern, f"{method} {path}"):
                if fault == "hang":
                    time.sleep(3600)
                self._reply(int(fault), {"error": "fault injected"})
                return
        for verb, pattern, name in ROUTES:
            match = re.fullmatch(pattern, path)
            if verb == method and match:
                groups = match.groupdict()
                params = {k: v for k, v in groups.items() if v is not None and k != "kind"}
                if "kind" in groups:  # "datasets" or "datasets/" for datasets; absent or "models" for models
                    params["kind"] = "dataset" if (groups["kind"] or "").startswith("dataset") else "model"
                getattr(self, name)(**params)
                return
        self._reply(404, {"error": f"no route {method} {path}"})

    def _reply(
        self,
        status: int,
        payload: object = None,
        headers: dict[str, str] | None = None,
        raw: bytes | None = None,
    ) -> None:
        body = raw if raw is not None else json.dumps(payload).encode()
        self.send_response(status)
        self.send_header(
            "Content-Type", "application/octet-stream" if raw is not None else "application/json"
        )
        self.send_header("Content-Length", str(len(body)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _error(self, status: int, code: str, message: str) -> None:
        self._reply(status, {"error": message}, {"X-Error-Code": code, "X-Error-Message": message})

    def _token(self) -> str | None:
        auth = self.headers.get("Authorization", "")
        return auth.removeprefix("Bearer ") if auth.startswith("Bearer ") else None

    def _authorised(self) -> bool:
        """Writes need the token; a wrong token is refused outright, as the Hub does."""
        token = self._token()
        if token != TOKEN:
            message = "Invalid credentials in Authorization header" if token else "Authorization needed"
            self._reply(401, {"error": message}, {"X-Error-Message": message})
            return False
        return True

    def _repo(self, kind: str, repo: str, write: bool = False) -> Repo | None:
        if write and not self._authorised():
            return None
        token = self._token()
        if token is not None and token != TOKEN:
            message = "Invalid credentials in Authorization header"
            self._reply(401, {"error": message}, {"X-Error-Message": message})
            return None
        found = self.hub.repos.get((kind, repo))
        if found is None or (found.private and token != TOKEN):
            self._error(404, "RepoNotFound", "Repository not found")
            return None
        return found

    def _revision(self, repo: Repo, rev: str) -> str | None:
        sha = repo.resolve(unquote(rev))
        if sha is None:
            self._error(404, "RevisionNotFound", f"Invalid rev id: {rev}")
        return sha

    # --- endpoints ----------------------------------------------------------------------------
    def whoami(self) -> None:
        if self._authorised():
            self._reply(200, {"type": "user", "name": USER, "orgs": [], "auth": {"type": "access_token"}})

    def create_repo(self) -> None:
        if not self._authorised():
            return
        spec = json.loads(self.body)
        repo_id = f"{spec.get('organization') or USER}/{spec['name']}"
        kind = spec.get("type") or "model"
        prefix = "datasets/" if kind == "dataset" else ""
        url = f"http://{self.headers['Host']}/{prefix}{repo_id}"
        if self.hub.create(kind, repo_id, bool(spec.get("private"))):
            self._reply(200, {"url": url, "name": repo_id})
        else:
            self._reply(409, {"error": "You already created this repo", "url": url})

    def preupload(self, kind: str, repo: str, rev: str) -> None:
        found = self._repo(kind, repo, write=True)
        if found is None or (sha := self._revision(found, rev)) is None:
            return
        files = found.commits[sha]
        listed = json.loads(self.body)["files"]
        self._reply(200, {"files": [
            {"path": f["path"], "uploadMode": "regular", "shouldIgnore": False,
             "oid": blob_id(files[f["path"]]) if f["path"] in files else None}
            for f in listed
        ]})  # fmt: skip

    def commit(self, kind: str, repo: str, rev: str) -> None:
        found = self._repo(kind, repo, write=True)
        if found is None or (sha := self._revision(found, rev)) is None:
            return
        lines = [json.loads(line) for line in self.body.splitlines() if line.strip()]
        header = lines[0]["value"]
        if header.get("parentCommit") not in (None, sha):
            self._reply(412, {"error": "A commit has happened since. Please refresh and try again."})
            return
        files = dict(found.commits[sha])
        for line in lines[1:]:
            value = line["value"]
            if line["key"] == "file":
                files[value["path"]] = base64.b64decode(value["content"])
            elif line["key"] == "deletedFile":
                files.pop(value["path"], None)
            elif line["key"] == "deletedFolder":
                files = {p: c for p, c in files.items() if not p.startswith(value["path"].rstrip("/") + "/")}
            else:
                self._reply(400, {"error": f"unsupported operation {line['key']}"})
                return
        new = hashlib.sha1(uuid.uuid4().bytes).hexdigest()
        with self.hub.lock:
            found.commits[new] = files
            branch = unquote(rev) if unquote(rev) in found.refs else "main"
            found.refs[branch] = new
        prefix = "datasets/" if kind == "dataset" else ""
        self._reply(200, {"commitUrl": f"http://{self.headers['Host']}/{prefix}{repo}/commit/{new}",
                          "commitOid": new, "success": True})  # fmt: skip

    def branch(self, kind: str, repo: str, branch: str) -> None:
        found = self._repo(kind, repo, write=True)
        if found is None:
            return
        start = json.loads(self.body or b"{}").get("startingPoint") or "main"
        if (sha := self._revision(found, start)) is None:
            return
        if unquote(branch) in found.refs:
            self._reply(409, {"error": "Reference already exists"})
            return
        found.refs[unquote(branch)] = sha
        self._reply(200, {})

    def info(self, kind: str, repo: str, rev: str = "main") -> None:
        found = self._repo(kind, repo)
        if found is None or (sha := self._revision(found, rev)) is None:
            return
        files = found.commits[sha]
        self._reply(200, {
            "id": repo, "_id": repo, "sha": sha, "private": found.private, "author": repo.split("/")[0],
            "siblings": [{"rfilename": p} for p in sorted(files)], "tags": [], "downloads": 0, "likes": 0,
            "lastModified": "2026-01-01T00:00:00.000Z", "disabled": False, "gated": False,
        })  # fmt: skip

    def tree(self, kind: str, repo: str, rev: str, path: str = "") -> None:
        found = self._repo(kind, repo)
        if found is None or (sha := self._revision(found, rev)) is None:
            return
        prefix = path.strip("/")
        recursive = self.query.get("recursive", ["false"])[0].lower() in ("1", "true")
        entries, folders = [], set()
        for name, content in sorted(found.commits[sha].items()):
            if prefix and not name.startswith(prefix + "/"):
                continue
            rest = name[len(prefix) + 1 :] if prefix else name
            parts = rest.split("/")
            for depth in range(1, len(parts)):
                if recursive or depth == 1:
                    folders.add("/".join(([prefix] if prefix else []) + parts[:depth]))
            if recursive or len(parts) == 1:
                entries.append({"type": "file", "path": name, "size": len(content), "oid": blob_id(content)})
        entries += [
            {"type": "directory", "path": f, "oid": blob_id(f.encode()), "size": 0} for f in sorted(folders)
        ]
        self._reply(200, entries)

    def list(self, kind: str) -> None:
        author = self.query.get("author", [None])[0]
        search = self.query.get("search", [""])[0]
        rows = [
            {"id": repo_id, "_id": repo_id, "private": repo.private, "sha": repo.refs["main"], "tags": []}
            for (k, repo_id), repo in sorted(self.hub.repos.items())
            if k == kind and (author is None or repo_id.split("/")[0] == author) and search in repo_id
            and (not repo.private or self._token() == TOKEN)
        ]  # fmt: skip
        self._reply(200, rows)

    def validate_yaml(self) -> None:
        self._reply(200, {"errors": [], "warnings": []})

    def resolve(self, kind: str, repo: str, rev: str, path: str) -> None:
        found = self._repo(kind, repo)
        if found is None or (sha := self._revision(found, rev)) is None:
            return
        content = found.commits[sha].get(path)
        if content is None:
            self._error(404, "EntryNotFound", f"{path} does not exist")
            return
        headers = {"X-Repo-Commit": sha, "ETag": f'"{blob_id(content)}"', "Accept-Ranges": "bytes"}
        self._reply(200, headers=headers, raw=content)


class HubServer:
    """Start on a free loopback port; `endpoint` is what HF_ENDPOINT should be."""

    def __init__(self) -> None:
        self.hub = Hub()
        handler = type("BoundHandler", (Handler,), {"hub": self.hub})
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}"

    def __enter__(self) -> HubServer:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()
