"""Where a trainer's networks run (`--device`), resolved alike by every command that takes it."""

import torch

from idrl.errors import IdrlError


def resolve_device(name: str) -> torch.device:
    """`--device`: "auto" (CUDA if available, else CPU), "cpu" or "cuda"; `IdrlError` if unusable."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise IdrlError("--device cuda: no CUDA device is visible to torch; use --device cpu")
    if name not in ("cpu", "cuda"):
        raise IdrlError(f"--device must be auto, cpu or cuda, got {name!r}")
    return torch.device(name)
