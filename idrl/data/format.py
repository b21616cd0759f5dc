"""The idrl dataset format on top of Minari (HDF5 backend): ids, metadata schema, versions.

A dataset is a plain Minari dataset; idrl adds:

* per step, in ``infos/state``, the true undelayed state s_t (T+1 rows), kept for analysis and
  reachable only through the loader's `oracle_states`; the stored ``observations`` are the delayed
  o_t = s_{max(t-D,0)} the policy acted on;
* per episode, the attribute ``pre_actions`` ((D, |A|) float, the pre-episode actions a_{-D..-1})
  and ``return`` (the undiscounted episode return);
* in the dataset metadata, the key ``idrl`` holding `DatasetMeta` as JSON.

Ids follow ``<namespace>/<task>-d<D>-<policy>-v<N>``, for example ``idrl/hopper-v4-d5-expert-v0``:
the task is the Gymnasium id in lower case, D the delay, policy ``random`` or ``expert``. A namespace
is required (Minari's Hub remote breaks on namespace-less ids) and must have at least 2 characters.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Any

from idrl.delay import PreActions, check_delay, parse_pre_actions
from idrl.errors import IdrlError

FORMAT_VERSION = 1
META_KEY = "idrl"
STATE_INFO = "state"
PRE_ACTIONS_ATTR = "pre_actions"
RETURN_ATTR = "return"
DEFAULT_NAMESPACE = "idrl"

_ID_RE = re.compile(
    r"^(?P<ns>[A-Za-z0-9_.-]{2,}(/[A-Za-z0-9_.-]+)*)/(?P<name>[A-Za-z0-9_.-]+)-v(?P<version>\d+)$"
)


def default_dataset_id(env_id: str, delay: int, policy: str, version: int = 0) -> str:
    """The standard id of a dataset of `policy` on `env_id` under delay D."""
    return f"{DEFAULT_NAMESPACE}/{env_id.lower()}-d{delay}-{policy}-v{version}"


def check_dataset_id(dataset_id: str) -> str:
    """Return `dataset_id` if it is ``namespace/name-vN`` with a namespace of 2+ characters."""
    if not _ID_RE.match(dataset_id):
        raise IdrlError(
            f"bad dataset id {dataset_id!r}: use namespace/name-vN, for example {default_dataset_id('Hopper-v4', 5, 'expert')}"
        )
    return dataset_id


@dataclass(frozen=True)
class PolicyInfo:
    """The policy that acted: its name, the hash of its weights, and its return in this data."""

    name: str
    checkpoint_hash: str | None
    return_mean: float
    return_std: float


@dataclass(frozen=True)
class DatasetMeta:
    """What idrl records about a dataset, stored under the metadata key ``idrl``."""

    env_id: str
    delay: int
    pre_actions: PreActions
    policy: PolicyInfo
    seed: int  # episode i was reset with seed + i
    num_episodes: int
    num_steps: int
    return_mean: float
    return_std: float
    format_version: int = FORMAT_VERSION
    software: dict[str, str] = field(default_factory=dict)
    command: str | None = None
    config: dict[str, Any] = field(default_factory=dict)  # the collect config, to repeat the run
    policy_card: dict[str, Any] | None = None  # the shipped expert's card, when an expert acted
    git_commit: str | None = None

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["pre_actions"] = self.pre_actions.value
        return out

    @staticmethod
    def from_json(raw: Any, where: str) -> DatasetMeta:
        """Parse and validate; `IdrlError` naming `where` if the metadata is missing or malformed."""
        if not isinstance(raw, dict):
            raise IdrlError(
                f"{where} has no idrl metadata (no delay recorded): it was not written by idrl collect"
            )
        try:
            version = int(raw["format_version"])
            if version > FORMAT_VERSION:
                raise IdrlError(
                    f"{where} uses idrl format {version}; this idrl reads up to {FORMAT_VERSION}: upgrade idrl"
                )
            return DatasetMeta(
                env_id=str(raw["env_id"]),
                delay=check_delay(raw["delay"]),
                pre_actions=parse_pre_actions(raw["pre_actions"]),
                policy=PolicyInfo(**raw["policy"]),
                seed=int(raw["seed"]),
                num_episodes=int(raw["num_episodes"]),
                num_steps=int(raw["num_steps"]),
                return_mean=float(raw["return_mean"]),
                return_std=float(raw["return_std"]),
                format_version=version,
                software=dict(raw.get("software", {})),
                command=raw.get("command"),
                config=dict(raw.get("config", {})),
                policy_card=raw.get("policy_card"),
                git_commit=raw.get("git_commit"),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise IdrlError(f"{where} has malformed idrl metadata ({type(err).__name__}: {err})") from None
