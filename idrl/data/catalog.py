"""What the `idrl datasets` commands report: the local catalogue, one dataset's card, a full check."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from idrl.data.format import RETURN_ATTR, DatasetMeta
from idrl.data.loader import MAIN_FILE, METADATA_FILE, load_dataset, read_metadata, resolve_dataset
from idrl.data.writer import dataset_root
from idrl.errors import IdrlError


@dataclass(frozen=True)
class CatalogEntry:
    dataset_id: str
    path: Path
    meta: DatasetMeta


def list_datasets(root: str | Path | None = None) -> list[CatalogEntry]:
    """Every idrl dataset under the root (hidden folders, such as unfinished writes, are skipped)."""
    base = dataset_root(root)
    entries = []
    for meta_file in sorted(base.glob(f"**/data/{METADATA_FILE}")):
        folder = meta_file.parent.parent
        rel = folder.relative_to(base)
        if any(part.startswith(".") for part in rel.parts):
            continue
        try:
            _, meta = read_metadata(folder, rel.as_posix())
        except IdrlError:
            continue  # a Minari dataset that idrl did not write
        entries.append(CatalogEntry(rel.as_posix(), folder, meta))
    return entries


def describe(ref: str | Path, root: str | Path | None = None) -> str:
    """The dataset's idrl metadata as readable lines."""
    folder, name = resolve_dataset(ref, root)
    raw, meta = read_metadata(folder, name)
    lines = [
        f"dataset      {raw.get('dataset_id', name)}",
        f"path         {folder}",
        f"environment  {meta.env_id}",
        f"delay        {meta.delay}",
        f"pre-actions  {meta.pre_actions.value}",
        f"policy       {meta.policy.name} (weights sha256 {meta.policy.checkpoint_hash or '-'})",
        f"episodes     {meta.num_episodes}",
        f"steps        {meta.num_steps}",
        f"return       {meta.return_mean:.2f} +- {meta.return_std:.2f}",
        f"seeds        episode i reset with seed {meta.seed} + i",
        f"format       idrl {meta.format_version}, minari {raw.get('minari_version', '?')}",
        f"command      {meta.command or '-'}",
        f"git commit   {meta.git_commit or '-'}",
        f"software     {json.dumps(meta.software)}",
    ]
    return "\n".join(lines)


def check(ref: str | Path, root: str | Path | None = None) -> str:
    """Load the whole dataset, verify it, and summarise; `IdrlError` on the first problem found.

    Beyond shapes and metadata (checked by the loader) it verifies the delay itself: every stored
    observation must equal the true state D steps earlier, o_t = s_max(t-D,0), and every episode's
    recorded return must equal the sum of its rewards. The summary ends with its content checksum
    and which of the manifest's records it is, if any: a standard dataset verified in seconds,
    without regenerating it.
    """
    data = load_dataset(ref, root)
    states = data.oracle_states()
    for e in range(data.num_episodes):
        o, t = data.obs_starts[e], data.lengths[e]
        seen = states[o + np.maximum(np.arange(t + 1) - data.delay, 0)]
        if not np.array_equal(data.observations[o : o + t + 1], seen):
            raise IdrlError(
                f"{data.name}: episode {e}'s observations are not its states delayed by {data.delay} steps"
            )
    returns = data.episode_returns()
    with h5py.File(data.path / "data" / MAIN_FILE, "r") as file:
        recorded = np.array(
            [file[f"episode_{e}"].attrs.get(RETURN_ATTR, np.nan) for e in range(data.num_episodes)]
        )
    if not np.allclose(recorded, returns):
        raise IdrlError(f"{data.name}: recorded episode returns differ from the sums of the stored rewards")
    from idrl.data.manifest import content_checksum, read_manifest

    checksum = content_checksum(data, states)
    entry = next((e for e in read_manifest() if e.id == data.name), None)
    if entry is None:
        standing = "not a standard dataset"
    elif data.num_episodes != entry.episodes:
        standing = f"not the standard dataset of this id, which has {entry.episodes} episodes"
    else:
        standing = entry.recorded_as(checksum) or (
            "the standard id, but none of the manifest's checksums: made on other software or CPU"
        )
    lengths = data.lengths
    return "\n".join(
        [
            f"OK {data.name}",
            f"environment  {data.meta.env_id}",
            f"delay        {data.delay} (pre-episode actions: {data.meta.pre_actions.value})",
            f"episodes     {data.num_episodes}",
            f"steps        {data.num_steps} (episode length {lengths.min()}..{lengths.max()}, mean {lengths.mean():.1f})",
            f"return       mean {returns.mean():.2f}, std {returns.std():.2f}, min {returns.min():.2f}, max {returns.max():.2f}",
            f"endings      {int(data.terminations.sum())} terminated, {int(data.truncations.sum())} truncated",
            f"checksum     {checksum} ({standing})",
        ]
    )
