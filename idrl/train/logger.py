"""Run logs: every metric goes to ``metrics.jsonl`` (one JSON object a line) and to TensorBoard."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from idrl.fileutil import write_text_atomic


class RunLogger:
    """Append-only metrics of one run folder; on resume it truncates rows past the checkpoint."""

    def __init__(self, run_dir: Path, resume_step: int | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.path = run_dir / "metrics.jsonl"
        if resume_step is not None and self.path.exists():  # drop rows the resumed run will redo
            rows = [line for line in self.path.read_text().splitlines() if _step(line) <= resume_step]
            write_text_atomic(self.path, "".join(f"{row}\n" for row in rows))  # a kill here loses no row
        elif resume_step is None:
            self.path.write_text("")
        self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=resume_step)

    def log(self, step: int, **metrics: float) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps({"step": step, **metrics}) + "\n")
        for key, value in metrics.items():
            self.tb.add_scalar(key, value, step)

    def close(self) -> None:
        self.tb.close()


def _step(line: str) -> float:
    """A row's step; a line cut short (a process killed while appending it) sorts after every step."""
    try:
        return json.loads(line)["step"]
    except (ValueError, KeyError):
        return float("inf")


def last_step(run_dir: Path) -> int | None:
    """The step of the last complete row of a run's metrics.jsonl (read from its end), or None."""
    try:
        with open(Path(run_dir) / "metrics.jsonl", "rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 8192))
            lines = f.read().splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        with contextlib.suppress(ValueError, KeyError, TypeError):
            return int(json.loads(line)["step"])
    return None


def latest(run_dir: Path, key: str) -> float | None:
    """The last value of `key` in a run's metrics.jsonl (say "eval/return"), or None."""
    value = None
    with contextlib.suppress(OSError), open(Path(run_dir) / "metrics.jsonl") as f:
        for line in f:
            if f'"{key}"' in line:
                with contextlib.suppress(ValueError, KeyError):
                    value = json.loads(line)[key]
    return value
