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
STEP_KEYS = ("actions", "rewards", "terminations", "truncations")


def resolve_dataset(ref: str | Path, root: str | Path | None = None) -> tuple[Path, str]:
    """The dataset folder (holding ``data/``) and a display name, for an id or a path.

    A path may name the dataset folder, its ``data/`` folder, or ``data/main_data.hdf5``.
    """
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
                start = self.obs_starts[e]
                file[f"episode_{e}/infos/{STATE_INFO}"].read_direct(
                    out, dest_sel=np.s_[start : start + self.lengths[e] + 1]
                )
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
    file = folder / "data" / MAIN_FILE
    try:
        return h5py.File(file, "r")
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
    obs0 = file[f"{groups[0]}/observations"]
    act0 = file[f"{groups[0]}/actions"]
    if obs0.ndim != 2 or act0.ndim != 2:
        raise IdrlError(f"{name}: observations and actions must be 2-D arrays")
    obs_dim, act_dim = obs0.shape[1], act0.shape[1]
    lengths = np.empty(n_episodes, dtype=np.int64)
    for e, g in enumerate(groups):
        grp = file[g]
        t = grp["actions"].shape[0]
        lengths[e] = t
        shapes = {
            "observations": (grp["observations"].shape, (t + 1, obs_dim)),
            "actions": (grp["actions"].shape, (t, act_dim)),
            f"infos/{STATE_INFO}": (grp[f"infos/{STATE_INFO}"].shape, (t + 1, obs_dim)),
            **{k: (grp[k].shape, (t,)) for k in STEP_KEYS[1:]},
        }
        for key, (got, want) in shapes.items():
            if tuple(got) != want:
                raise IdrlError(
                    f"{name}: episode {e} has {key} of shape {tuple(got)}, expected {want} (inconsistent shapes)"
                )
        if t < 1:
            raise IdrlError(f"{name}: episode {e} has no steps")
    steps, obs_rows = int(lengths.sum()), int(lengths.sum() + n_episodes)
    if steps != meta.num_steps or n_episodes != meta.num_episodes:
        raise IdrlError(
            f"{name}: holds {n_episodes} episodes / {steps} steps, its idrl metadata says {meta.num_episodes} / {meta.num_steps}"
        )
    step_starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    obs_starts = step_starts + np.arange(n_episodes)
    observations = np.empty((obs_rows, obs_dim), dtype=obs0.dtype)
    actions = np.empty((steps, act_dim), dtype=act0.dtype)
    rewards = np.empty(steps, dtype=np.float64)
    terminations = np.empty(steps, dtype=bool)
    truncations = np.empty(steps, dtype=bool)
    pre_actions = np.empty((n_episodes, meta.delay, act_dim), dtype=act0.dtype)
    for e, g in enumerate(groups):
        grp, o, s, t = file[g], obs_starts[e], step_starts[e], lengths[e]
        grp["observations"].read_direct(observations, dest_sel=np.s_[o : o + t + 1])
        grp["actions"].read_direct(actions, dest_sel=np.s_[s : s + t])
        grp["rewards"].read_direct(rewards, dest_sel=np.s_[s : s + t])
        grp["terminations"].read_direct(terminations, dest_sel=np.s_[s : s + t])
        grp["truncations"].read_direct(truncations, dest_sel=np.s_[s : s + t])
        pre = grp.attrs.get(PRE_ACTIONS_ATTR)
        if pre is None or np.shape(pre) != (meta.delay, act_dim):
            raise IdrlError(f"{name}: episode {e} lacks its ({meta.delay}, {act_dim}) pre-episode actions")
        pre_actions[e] = pre
    return DelayedDataset(
        name=name,
        path=folder,
        meta=meta,
        observations=observations,
        actions=actions,
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        pre_actions=pre_actions,
        lengths=lengths,
        obs_starts=obs_starts,
        step_starts=step_starts,
    )
