"""From a dataset id or path to flat in-memory arrays, validated against the idrl format.

Reading is vectorised: one h5py read per array per episode, straight into preallocated flat
arrays (no per-step Python loop), with episode start indices beside them. The true states are not
loaded; only `DelayedDataset.oracle_states` reads them, for analysis.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from idrl.data.format import META_KEY, PRE_ACTIONS_ATTR, STATE_INFO, DatasetMeta, check_dataset_id
from idrl.data.writer import dataset_root
from idrl.errors import IdrlError

MAIN_FILE = "main_data.hdf5"
METADATA_FILE = "metadata.json"


def resolve_dataset(ref: str | Path, root: str | Path | None = None) -> tuple[Path, str]:
    """The dataset folder (holding ``data/``) and a display name, for an id or a path.

    A path may name the dataset folder, its ``data/`` folder, or ``data/main_data.hdf5``;
    ``hf://ORG/NAME[/name-vN]`` is pulled from the Hugging Face Hub on first use.
    """
    if str(ref).startswith("hf://"):
        from idrl.hub.datasets import resolve_hf  # the network only when asked for

        return resolve_hf(str(ref), root), str(ref)
    path = Path(ref).expanduser()
    if path.exists():
        if path.is_file():
            path = path.parent
        if path.name == "data" and (path / METADATA_FILE).exists():
            path = path.parent
        if not (path / "data" / METADATA_FILE).is_file():
            raise IdrlError(f"{ref} is not a Minari dataset folder: no data/{METADATA_FILE} inside")
        return path, str(ref)
    ref = str(ref)
    if "/" not in ref or ref.startswith((".", "/", "~")):
        raise IdrlError(
            f"no dataset at {ref}: give an existing path or an id such as idrl/hopper-v4-d5-expert-v0"
        )
    check_dataset_id(ref)
    base = dataset_root(root)
    folder = base / ref
    if not (folder / "data" / METADATA_FILE).is_file():
        raise IdrlError(
            f"no dataset {ref} under {base}: see `idrl datasets list`, or collect it with `idrl collect`"
        )
    return folder, ref


def read_metadata(folder: Path, name: str) -> tuple[dict, DatasetMeta]:
    """Minari's metadata dict and idrl's part of it."""
    try:
        raw = json.loads((folder / "data" / METADATA_FILE).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise IdrlError(f"cannot read the metadata of {name}: {err}; re-collect or re-download it") from None
    return raw, DatasetMeta.from_json(raw.get(META_KEY), name)


@dataclass(frozen=True, eq=False)
class DelayedDataset:
    """A delayed-demonstration dataset as flat arrays. Episode e has T_e steps.

    Observations (delayed o_t) of episode e are rows ``obs_starts[e] .. obs_starts[e] + T_e``;
    its steps (actions, rewards, flags) are rows ``step_starts[e] .. step_starts[e] + T_e - 1``.
    """

    name: str
    path: Path
    meta: DatasetMeta
    observations: np.ndarray  # (sum T_e + 1, |S|)
    actions: np.ndarray  # (sum T_e, |A|)
    rewards: np.ndarray  # (sum T_e,)
    terminations: np.ndarray  # (sum T_e,) bool: true terminations only
    truncations: np.ndarray  # (sum T_e,) bool: time limits
    pre_actions: np.ndarray  # (E, D, |A|)
    lengths: np.ndarray  # (E,) T_e
    obs_starts: np.ndarray  # (E,)
    step_starts: np.ndarray  # (E,)

    @property
    def delay(self) -> int:
        return self.meta.delay

    @property
    def num_episodes(self) -> int:
        return len(self.lengths)

    @property
    def num_steps(self) -> int:
        return int(self.lengths.sum())

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[1]

    @property
    def act_dim(self) -> int:
        return self.actions.shape[1]

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of every episode."""
        return np.add.reduceat(self.rewards, self.step_starts) if self.num_steps else np.zeros(0)

    def oracle_states(self) -> np.ndarray:
        """The true, undelayed states s_t, laid out like `observations`. For analysis only.

        A delayed learner never sees these; they are read from disk on request, not at load.
        """
        out = np.empty_like(self.observations)
        with _open(self.path, self.name) as file:
            for e in range(self.num_episodes):
                start, rows = self.obs_starts[e], self.lengths[e] + 1
                states = file.get(f"episode_{e}/infos/{STATE_INFO}")
                if states is None or states.shape != (rows, self.obs_dim):
                    got = None if states is None else states.shape
                    raise IdrlError(
                        f"{self.name}: episode {e} has true states of shape {got}, expected {(rows, self.obs_dim)}"
                    )
                states.read_direct(out, dest_sel=np.s_[start : start + rows])
        return out


def choose_episodes(num_episodes: int, k: int | None, seed: int = 0) -> np.ndarray:
    """K episode indices chosen reproducibly (all when k is None), sorted.

    The first K of one seeded permutation, so smaller subsets nest in larger ones (10 in 100 in 1000).
    """
    if k is None:
        return np.arange(num_episodes)
    if not 1 <= k <= num_episodes:
        raise IdrlError(
            f"--n-traj must be between 1 and {num_episodes} (the episodes in the dataset), got {k}"
        )
    return np.sort(np.random.default_rng(seed).permutation(num_episodes)[:k])


def _open(folder: Path, name: str) -> h5py.File:
    """Open read-only with small caches: every byte is read once, and HDF5's default metadata
    cache (growing to 32 MB) and chunk caches would add half the data's size to peak memory."""
    file = folder / "data" / MAIN_FILE
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    config = fapl.get_mdc_config()
    config.set_initial_size, config.initial_size, config.min_size, config.max_size = (
        True,
        1 << 20,
        1 << 20,
        1 << 20,
    )
    fapl.set_mdc_config(config)
    fapl.set_cache(0, 0, 0, 0.75)  # no chunk cache
    try:
        return h5py.File(h5py.h5f.open(str(file).encode(), h5py.h5f.ACC_RDONLY, fapl))
    except OSError as err:
        raise IdrlError(
            f"cannot open {file} ({err}): the file is missing, truncated or corrupt; re-collect or re-download {name}"
        ) from None


def load_dataset(ref: str | Path, root: str | Path | None = None) -> DelayedDataset:
    """Load and validate a dataset by id (under the Minari root, or `root`) or by path."""
    folder, name = resolve_dataset(ref, root)
    raw, meta = read_metadata(folder, name)
    try:
        with _open(folder, name) as file:
            return _read(file, folder, name, raw, meta)
    except (KeyError, OSError, ValueError, TypeError) as err:
        raise IdrlError(
            f"{name} does not match the idrl format ({type(err).__name__}: {err}); re-collect or re-download it"
        ) from None


def _read(file: h5py.File, folder: Path, name: str, raw: dict, meta: DatasetMeta) -> DelayedDataset:
    n_episodes = int(raw.get("total_episodes", -1))
    groups = [f"episode_{e}" for e in range(n_episodes)]
    if n_episodes < 1 or any(g not in file for g in groups):
        raise IdrlError(f"{name}: metadata announces {n_episodes} episodes but the file holds {len(file)}")
    # Pass 1 opens only `actions`, for the lengths; pass 2 checks each array's shape as it reads it.
    # Arrays are opened per episode and dropped after use (open datasets hold HDF5 memory).
    shapes = [h5py.h5d.open(file[g].id, b"actions").shape for g in groups]
    if any(len(shape) != 2 for shape in shapes):
        raise IdrlError(f"{name}: actions must be 2-D arrays (steps, action dims)")
    act_dim = shapes[0][1]
    obs_dim = file[f"{groups[0]}/observations"].shape[-1]
    lengths = np.array([shape[0] for shape in shapes], dtype=np.int64)
    if lengths.min() < 1:
        raise IdrlError(f"{name}: episode {int(lengths.argmin())} has no steps")
    steps, obs_rows = int(lengths.sum()), int(lengths.sum() + n_episodes)
    step_starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    obs_starts = step_starts + np.arange(n_episodes)
    observations = np.empty((obs_rows, obs_dim), dtype=file[f"{groups[0]}/observations"].dtype)
    actions = np.empty((steps, act_dim), dtype=file[f"{groups[0]}/actions"].dtype)
    flat = {
        "actions": actions,
        "rewards": np.empty(steps, dtype=np.float64),
        "terminations": np.empty(steps, dtype=bool),
        "truncations": np.empty(steps, dtype=bool),
    }
    pre_actions = np.empty((n_episodes, meta.delay, act_dim), dtype=actions.dtype)
    for e, g in enumerate(groups):  # pass 2: whole-dataset reads into row ranges of the flat arrays
        group = file[g]
        o, s, t = obs_starts[e], step_starts[e], lengths[e]
        targets = {"observations": observations[o : o + t + 1], **{k: v[s : s + t] for k, v in flat.items()}}
        for key, out in targets.items():
            dset = h5py.h5d.open(group.id, key.encode())
            if dset.shape != out.shape:
                raise IdrlError(
                    f"{name}: episode {e} has {key} of shape {dset.shape}, expected {out.shape} (inconsistent shapes)"
                )
            dset.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
        pre = group.attrs.get(PRE_ACTIONS_ATTR)
        if pre is None or np.shape(pre) != (meta.delay, act_dim):
            raise IdrlError(f"{name}: episode {e} lacks its ({meta.delay}, {act_dim}) pre-episode actions")
        pre_actions[e] = pre
    if steps != meta.num_steps or n_episodes != meta.num_episodes:
        raise IdrlError(
            f"{name}: holds {n_episodes} episodes / {steps} steps, its idrl metadata says {meta.num_episodes} / {meta.num_steps}"
        )
    return DelayedDataset(
        name=name,
        path=folder,
        meta=meta,
        observations=observations,
        actions=actions,
        rewards=flat["rewards"],
        terminations=flat["terminations"],
        truncations=flat["truncations"],
        pre_actions=pre_actions,
        lengths=lengths,
        obs_starts=obs_starts,
        step_starts=step_starts,
    )
