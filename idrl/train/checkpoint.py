"""The one checkpoint format: a dict of tensors and plain values, written atomically.

Saved with `torch.save` and read back with ``weights_only=True`` (no arbitrary pickled objects):
networks, optimisers, replay buffers, RNG states and counters, everything a run needs to resume
exactly where it stopped.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from idrl.errors import IdrlError


def save_checkpoint(state: dict[str, object], path: Path) -> None:
    """Write `state` to `path` via a temporary file and an atomic rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, object]:
    try:
        return torch.load(path, weights_only=True, map_location="cpu")  # modules and optimisers move it back
    except (OSError, RuntimeError, EOFError) as err:
        raise IdrlError(f"cannot read the checkpoint {path} ({err}); start afresh without --resume") from None


def rng_state(rng: np.random.Generator) -> dict[str, object]:
    """A numpy generator's state plus torch's CPU generator, as checkpoint values."""
    state = {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(rng: np.random.Generator, state: dict[str, object]) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
