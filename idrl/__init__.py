"""idrl: imitation learning from delayed demonstrations.

The short public API (imported lazily, so that ``import idrl.delay``, which Minari's
``recover_environment`` does, stays light):

* `make_env(env_id, delay, observation="delayed"|"augmented", pre_actions="zeros"|"random")`
* `load_dataset(id_or_path)` -> `DelayedDataset` (flat arrays, metadata, `oracle_states()`)
* `AugmentedSampler(data, delay=None, ...)`, `DelayedSampler(data, ...)`, `choose_episodes(n, k, seed)`
* `collect(CollectConfig(...))` -> the written dataset's folder
* `load_policy(path)` -> a policy that acts without the training code
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "make_env": "idrl.envs",
    "load_dataset": "idrl.data.loader",
    "DelayedDataset": "idrl.data.loader",
    "choose_episodes": "idrl.data.loader",
    "AugmentedSampler": "idrl.data.samplers",
    "DelayedSampler": "idrl.data.samplers",
    "collect": "idrl.data.collect",
    "CollectConfig": "idrl.data.collect",
    "load_policy": "idrl.policy",
    "IdrlError": "idrl.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'idrl' has no attribute {name!r}")
