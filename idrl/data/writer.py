"""Atomic Minari writes: a dataset appears complete under its id, or not at all.

Minari writes into a hidden temporary root beside the final folder; the finished folder is renamed
into place at the end. Ctrl-C, an exception or a kill leaves no partial dataset under the id (a
killed run may leave a hidden ``.idrl-tmp-*`` folder, which Minari's listing ignores).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from minari.data_collector import EpisodeBuffer
from minari.namespace import create_namespace, list_local_namespaces

from idrl import interrupt
from idrl.data.format import (
    META_KEY,
    PRE_ACTIONS_ATTR,
    RETURN_ATTR,
    STATE_INFO,
    DatasetMeta,
    PolicyInfo,
    check_dataset_id,
)
from idrl.delay import PreActions
from idrl.envs import make_env
from idrl.errors import IdrlError
from idrl.fileutil import atomic_dir
from idrl.provenance import git_commit, software_versions
from idrl.rollout import Episode

CHUNK_EPISODES = 100  # episodes buffered in memory between writes


def dataset_root(out: str | Path | None = None) -> Path:
    """The Minari dataset root: `out` if given, else ``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``."""
    if out is not None:
        return Path(out).expanduser().resolve()
    env = os.environ.get("MINARI_DATASETS_PATH")
    return Path(env).expanduser().resolve() if env else Path.home() / ".minari" / "datasets"


@contextlib.contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """Point Minari at `root` for the duration (Minari reads the variable at every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def register_namespace(dataset_id: str, root: Path) -> None:
    """Create the Minari namespace of `dataset_id` under `root` if it is missing (Minari lists by it)."""
    namespace = minari.dataset.minari_dataset.parse_dataset_id(dataset_id)[0]
    with minari_root(root):
        if namespace not in list_local_namespaces():
            create_namespace(namespace)


def _buffer(index: int, ep: Episode) -> EpisodeBuffer:
    return EpisodeBuffer(
        id=index,
        seed=ep.seed,
        observations=ep.observations,
        actions=ep.actions,
        rewards=ep.rewards,
        terminations=ep.terminations,
        truncations=ep.truncations,
        infos={STATE_INFO: ep.states},
    )


def write_dataset(
    episodes: Iterable[Episode],
    dataset_id: str,
    *,
    env_id: str,
    delay: int,
    pre_actions: PreActions,
    policy_name: str,
    checkpoint_hash: str | None,
    seed: int,
    root: Path,
    force: bool = False,
    command: str | None = None,
    config: dict | None = None,
    policy_card: dict | None = None,
    description: str | None = None,
) -> Path:
    """Write `episodes` as the Minari dataset `dataset_id` under `root`; return its folder.

    An existing dataset under that id is refused unless `force`, and is replaced only once the new
    one is complete.
    """
    check_dataset_id(dataset_id)
    target = root / dataset_id
    if target.exists() and not force:
        raise IdrlError(
            f"dataset {dataset_id} already exists at {target}: pass --force to replace it, or bump -vN"
        )
    register_namespace(dataset_id, root)  # outside the temporary folder: harmless
    env = make_env(env_id, delay, observation="delayed", pre_actions=pre_actions.value)  # for the env spec
    with env, atomic_dir(target, replace=True) as tmp, interrupt.cooperative():
        returns: list[float] = []
        steps = 0
        dataset: minari.MinariDataset | None = None
        chunk: list[EpisodeBuffer] = []
        episode_attrs: list[dict] = []

        def flush() -> None:
            nonlocal dataset
            with minari_root(tmp), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Minari warns on every optional metadata field
                if dataset is None:
                    dataset = minari.create_dataset_from_buffers(
                        dataset_id,
                        chunk,
                        env=env,
                        eval_env=env.spec,
                        algorithm_name=policy_name,
                        author={"idrl"},
                        description=description,
                        data_format="hdf5",
                        requirements=["idrl", f"gymnasium>={gym.__version__.split('.')[0]}"],
                    )
                else:
                    dataset.storage.update_episodes(chunk)
            chunk.clear()

        for index, ep in enumerate(episodes):
            interrupt.check()
            chunk.append(_buffer(index, ep))
            episode_attrs.append({PRE_ACTIONS_ATTR: ep.pre_actions, RETURN_ATTR: ep.ret})
            returns.append(ep.ret)
            steps += ep.length
            if len(chunk) >= CHUNK_EPISODES:
                flush()
        if chunk:
            flush()
        if dataset is None:
            raise IdrlError("no episodes to write")
        rets = np.asarray(returns)
        meta = DatasetMeta(
            env_id=env_id,
            delay=delay,
            pre_actions=pre_actions,
            policy=PolicyInfo(policy_name, checkpoint_hash, float(rets.mean()), float(rets.std())),
            seed=seed,
            num_episodes=len(returns),
            num_steps=steps,
            return_mean=float(rets.mean()),
            return_std=float(rets.std()),
            software=software_versions(),
            command=command,
            config=config or {},
            policy_card=policy_card,
            git_commit=git_commit(),
        )
        interrupt.check()
        dataset.storage.update_episode_metadata(episode_attrs)
        dataset.storage.update_metadata({META_KEY: meta.to_json()})
        # Minari wrote <tmp>/<id>/data; the dataset folder itself is what moves into place.
        for item in (tmp / dataset_id).iterdir():
            shutil.move(str(item), tmp / item.name)
        shutil.rmtree(tmp / dataset_id.split("/")[0])
    return target
