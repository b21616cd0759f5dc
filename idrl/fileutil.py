"""Atomic writes: every output appears complete or not at all, and nothing existing is lost; and
claims on run folders, so that no two processes train into one folder at once."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

from idrl.errors import IdrlError

TMP_MARK = ".idrl-tmp-"
OWNER = ".owner"  # "<host> <pid>" of the process training in a run folder


@contextlib.contextmanager
def atomic_dir(target: Path, replace: bool = False) -> Iterator[Path]:
    """Yield an empty hidden folder beside `target`; on success it becomes `target`.

    On any exception (Ctrl-C included) the folder is removed and `target` is untouched. With
    `replace`, an existing `target` is moved aside first and deleted only after the new one is in
    place. Hidden names keep a killed run's leftovers out of Minari's dataset listing.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists() and not replace:
        raise FileExistsError(target)
    tmp = target.parent / f"{TMP_MARK}{target.name}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        yield tmp
        if target.exists():
            old = target.parent / f"{TMP_MARK}{target.name}-old-{uuid.uuid4().hex[:8]}"
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` (its folder made if missing) through a temporary file renamed over it,
    so that a reader never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f"{TMP_MARK}{path.name}-{uuid.uuid4().hex[:8]}"
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class FolderInUse(IdrlError):
    """A run folder another live process works in (a sweep skips such a cell rather than fail it)."""


def _me() -> str:
    return f"{socket.gethostname()} {os.getpid()}"


def _alive(owner: str) -> bool:
    """Whether the process named by an owner line may still run: a live pid on this host, or any
    process on another host (which cannot be checked from here)."""
    host, _, pid = owner.partition(" ")
    if host != socket.gethostname():
        return True
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def holder(folder: Path) -> str | None:
    """The "<host> <pid>" of the live process that claims `folder`, if any."""
    try:
        owner = (Path(folder) / OWNER).read_text().strip()
    except OSError:
        return None
    return owner if _alive(owner) else None


def activity(folder: Path) -> str:
    """ "running in process PID on HOST" while a live process claims `folder`, else "stopped"."""
    owner = holder(folder)
    if owner is None:
        return "stopped"
    host, _, pid = owner.partition(" ")
    return f"running in process {pid} on {host}"


def claim(folder: Path) -> None:
    """Mark `folder` (made if missing) as worked on by this process, atomically (O_EXCL).

    `FolderInUse` if a live process holds it; a claim left by an ended process on this host is taken
    over, and one of this process is kept. Undone by `release`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path, me = folder / OWNER, _me()
    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                owner = path.read_text().strip()
            except FileNotFoundError:  # released meanwhile
                continue
            if owner == me:
                return
            if _alive(owner):
                host, _, pid = owner.partition(" ")
                raise FolderInUse(
                    f"{folder} is in use by process {pid} on {host}: wait for it to end or stop it "
                    f"(Ctrl-C checkpoints a run); if no such process runs, delete {path}"
                ) from None
            path.unlink(missing_ok=True)  # its process has ended
            continue
        with os.fdopen(fd, "w") as f:
            f.write(me)
        return


def release(folder: Path) -> None:
    """Drop this process's claim on `folder` (another's is left alone)."""
    path = Path(folder) / OWNER
    with contextlib.suppress(FileNotFoundError):
        if path.read_text().strip() == _me():
            path.unlink()
