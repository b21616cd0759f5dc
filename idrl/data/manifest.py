"""The standard datasets: a manifest of ids with everything needed to regenerate each bit for bit.

``datasets/manifest.json`` lists, per dataset: the id, task, delay, acting policy (``expert``: the
shipped one, pinned by its weights' sha256), episodes, seed, vector envs, pre-episode convention,
the 10- and 100-trajectory subsets (views: `choose_episodes(n, k, seed)`, nested), and, once
recorded, the content checksum and the software versions and CPU it was made with. `make`
regenerates a dataset from the shipped expert and compares checksums: equal on the same software
versions and CPU kernels (a network policy's float products round differently on another CPU).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from idrl.data.collect import CollectConfig, collect
from idrl.data.loader import DelayedDataset, load_dataset
from idrl.errors import IdrlError
from idrl.provenance import hardware, software_versions

MANIFEST = Path(__file__).resolve().parents[2] / "datasets" / "manifest.json"
SUBSETS = (10, 100)


def content_checksum(data: DelayedDataset, oracle_states: np.ndarray | None = None) -> str:
    """sha256 over every array a learner or an analysis can read, in episode order. `oracle_states`:
    the dataset's, when the caller has read them already (they are read from disk, seconds for 1M steps)."""
    digest = hashlib.sha256()
    arrays = (
        data.observations, data.actions, data.rewards, data.terminations, data.truncations,
        data.pre_actions, data.lengths, data.oracle_states() if oracle_states is None else oracle_states,
    )  # fmt: skip
    for array in arrays:
        digest.update(str((array.dtype.str, array.shape)).encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    return "sha256:" + digest.hexdigest()


@dataclass(frozen=True)
class ManifestEntry:
    id: str
    env_id: str
    delay: int
    episodes: int
    seed: int = 0
    num_envs: int = 10
    policy: str = "expert"
    pre_actions: str = "zeros"
    subsets: dict[str, dict[str, int]] = field(default_factory=dict)
    expert_sha256: str | None = None
    checksum: str | None = None
    software: dict[str, str] = field(default_factory=dict)
    hardware: dict[str, str] = field(default_factory=dict)  # `recorded_hardware()`; {} if unrecorded
    # the checksum on other CPUs, same software: [{"checksum": ..., "hardware": recorded_hardware()}]
    other_cpus: list[dict[str, Any]] = field(default_factory=list)
    command: str | None = None  # how to regenerate it; filled in on writing

    def recorded_as(self, checksum: str) -> str | None:
        """Which of this entry's records `checksum` is (the manifest's, or another CPU's), if any."""
        if checksum == self.checksum:
            return "the manifest's checksum"
        for other in self.other_cpus:
            if checksum == other["checksum"]:
                return f"the manifest's checksum for {cpu_name(other['hardware'])}"
        return None

    def collect_config(self, root: str | None, force: bool) -> CollectConfig:
        return CollectConfig(
            env_id=self.env_id, delay=self.delay, n_episodes=self.episodes, policy=self.policy, seed=self.seed,
            num_envs=self.num_envs, pre_actions=self.pre_actions, dataset_id=self.id, out=root, force=force,
        )  # fmt: skip


def read_manifest(path: Path | None = None) -> list[ManifestEntry]:
    path = path or MANIFEST
    if not path.exists():
        return []
    return [ManifestEntry(**raw) for raw in json.loads(path.read_text())["datasets"]]


def write_manifest(entries: list[ManifestEntry], path: Path | None = None) -> None:
    """Write the manifest atomically, its entries in the order of the tasks (`idrl.envs.TASKS`) and
    delays, whatever order they were shipped in."""
    from dataclasses import asdict

    from idrl.envs import TASKS

    order = {env_id: i for i, env_id in enumerate(TASKS)}
    path = path or MANIFEST
    tmp = path.with_name(f".{path.name}.tmp")
    entries = sorted(entries, key=lambda e: (order.get(e.env_id, len(order)), e.env_id, e.delay, e.id))
    rows = [{**asdict(e), "command": e.command or f"idrl datasets make {e.id}"} for e in entries]
    tmp.write_text(json.dumps({"format": 1, "datasets": rows}, indent=2) + "\n")
    tmp.replace(path)


def add_standard(env_id: str, delay: int, path: Path | None = None) -> tuple[ManifestEntry, bool]:
    """The standard dataset of a shipped expert (1,000 trajectories, seed 0), added to the manifest
    unless it is there already (then it is left as it is); returns the entry and whether it was
    added. Its checksum comes with `make(..., record=True)`."""
    from idrl.data.format import default_dataset_id

    dataset_id = default_dataset_id(env_id, delay, "expert")
    entries = read_manifest(path)
    for entry in entries:
        if entry.id == dataset_id:
            return entry, False
    entry = ManifestEntry(id=dataset_id, env_id=env_id, delay=delay, episodes=1000)
    write_manifest([*entries, entry], path)
    return entry, True


def standard_status(root: str | None = None, path: Path | None = None) -> list[tuple[ManifestEntry, bool]]:
    """Each standard dataset with whether it is under the Minari root already (else `make` it)."""
    from idrl.data.loader import METADATA_FILE
    from idrl.data.writer import dataset_root

    base = dataset_root(root)
    return [(e, (base / e.id / "data" / METADATA_FILE).is_file()) for e in read_manifest(path)]


def find_entry(dataset_id: str, path: Path | None = None) -> ManifestEntry:
    entries = read_manifest(path)
    for entry in entries:
        if entry.id == dataset_id:
            return entry
    known = ", ".join(e.id for e in entries) or "none"
    raise IdrlError(f"{dataset_id} is not a standard dataset; the manifest lists: {known}")


def version_differences(entry: ManifestEntry) -> list[str]:
    """The software whose version here differs from the one `entry` was made with, as
    'NAME MANIFEST (here HERE)': a checksum is reproducible bit for bit only on the same versions."""
    here = software_versions()
    return [
        f"{name} {made} (here {here.get(name, 'absent')})"
        for name, made in entry.software.items()
        if here.get(name) != made
    ]


def recorded_hardware() -> dict[str, str]:
    """What of this machine a dataset's bytes can depend on: the CPU and torch's kernel set."""
    here = hardware()
    return {"cpu": str(here["cpu"]), "torch_cpu": str(here["torch_cpu"])}


def cpu_name(recorded: dict[str, str]) -> str:
    """A `recorded_hardware()` record as a reader sees it: the CPU and its torch kernel set."""
    return f"{recorded['cpu']} (torch_cpu {recorded['torch_cpu']})"


def hardware_differences(entry: ManifestEntry) -> list[str]:
    """As `version_differences`, for the CPU `entry` was made on; [] when it was not recorded."""
    here = recorded_hardware()
    return [f"{name} {made} (here {here.get(name, '?')})" for name, made in entry.hardware.items()
            if here.get(name) != made]  # fmt: skip


def another_cpu(entry: ManifestEntry) -> bool:
    """Whether bytes made here that match none of `entry`'s checksums are another CPU's, to record
    beside them: the same software, on a CPU the entry has no checksum for (else it is a fault)."""
    here = recorded_hardware()
    return not version_differences(entry) and all(
        h != here for h in (entry.hardware, *(o["hardware"] for o in entry.other_cpus))
    )


def why_it_differs(entry: ManifestEntry) -> str:
    """The line for a dataset regenerated from `entry` (as recorded before the run) whose checksum is
    not the manifest's: the software that differs first (installable), else the CPU."""
    differs = f"{entry.id} differs from the manifest's checksum"
    if software := version_differences(entry):
        return f"{differs}; it was made with {', '.join(software)}: install those versions to reproduce it bit for bit"
    here = recorded_hardware()
    if not another_cpu(entry):
        return f"{differs} on the same software and CPU: please report it (its entry in datasets/manifest.json lists what was recorded)"
    if cpu := hardware_differences(entry):
        made_on = f"it was made on {', '.join(cpu)}"
    else:
        made_on = f"the manifest does not say which CPU it was made on (here {cpu_name(here)})"
    return (
        f"{differs} on the same software versions; {made_on}: a network policy's float products round "
        "differently on another CPU, so use the dataset as made here (runs record its checksum; "
        "`idrl datasets make --record` adds this CPU's) or regenerate it on such a CPU (datasets/README.md)"
    )


def make(
    dataset_id: str,
    root: str | None = None,
    force: bool = False,
    record: bool = False,
    manifest: Path | None = None,
    progress: bool = True,
) -> tuple[Path, str, bool | None]:
    """Regenerate a standard dataset; return its folder, its checksum, and whether it matches one of
    the manifest's records (None when the manifest has no checksum yet). With `record`, store
    checksum, software versions, CPU, the expert's hash and the subsets in the manifest; on the
    manifest's software but another CPU, the other bytes are added as that CPU's checksum instead."""
    entry = find_entry(dataset_id, manifest)
    if entry.policy == "expert" and entry.expert_sha256 is not None:
        from idrl.experts.zoo import find_expert
        from idrl.policy import load_policy

        shipped = load_policy(find_expert(entry.env_id, entry.delay).path).checkpoint_hash
        if shipped != entry.expert_sha256:
            raise IdrlError(
                f"the shipped expert for {entry.env_id} D={entry.delay} is not the one {dataset_id} was made with"
            )
    path = collect(
        entry.collect_config(root, force), progress=progress, command=f"idrl datasets make {dataset_id}"
    )
    data = load_dataset(path)
    checksum = content_checksum(data)
    matches = None if entry.checksum is None else entry.recorded_as(checksum) is not None
    if record and not matches:
        from dataclasses import replace

        here = recorded_hardware()
        if matches is False and not version_differences(entry):  # another CPU's bytes, or a fault
            others = [*entry.other_cpus, {"checksum": checksum, "hardware": here}]
            recorded = replace(entry, other_cpus=others) if another_cpu(entry) else entry
        else:
            subsets = {str(k): {"n_traj": k, "seed": entry.seed} for k in SUBSETS if k < entry.episodes}
            recorded = replace(
                entry, checksum=checksum, software=software_versions(), hardware=here, other_cpus=[],
                subsets=subsets, expert_sha256=data.meta.policy.checkpoint_hash,
            )  # fmt: skip
        if recorded != entry:  # a fault changes nothing: the manifest stays as it was
            write_manifest([recorded if e.id == dataset_id else e for e in read_manifest(manifest)], manifest)
    return path, checksum, matches
