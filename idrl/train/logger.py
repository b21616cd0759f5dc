"""Run logs: every metric goes to ``metrics.jsonl`` (one JSON object a line) and to TensorBoard."""

from __future__ import annotations

import json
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
