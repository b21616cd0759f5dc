"""Atomic writes: every output appears complete or not at all, and nothing existing is lost."""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

TMP_MARK = ".idrl-tmp-"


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
