"""The experiment grid: tasks x delays x demonstration counts x algorithms x seeds, run and filed.

A sweep is a YAML spec (`SweepSpec`). Each cell is one `idrl train` run in the same run folder the
command line would use, filed with `idrl results add` when it finishes. A sweep is resumable by
construction: a filed cell is skipped, a finished but unfiled one is filed, a stopped one resumes
from its checkpoint (bc, minutes long, restarts), and a crashed cell is retried (`retries`) while
the others go on. Datasets are made once, before any cell starts. Backends: ``local`` (a process
pool, one torch thread per cell) and ``ray`` (one task per cell, `pip install idrl[ray]`).

A sweep with a time limit (a batch job's, a session's) starts only the cells that the filed runs
of their kind say will finish in the time left, and stops the others at the limit, each at its
episode's end with a checkpoint, so that the next sweep resumes them instead of starting afresh.
A Ctrl-C or a kill stops the cells under way the same way (on both backends), and the sweep with them.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import itertools
import json
import os
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from idrl.delay import check_delay
from idrl.envs import check_env_id
from idrl.errors import IdrlError
from idrl.fileutil import FolderInUse, activity, holder
from idrl.provenance import git_commit, hardware
from idrl.train.logger import last_step, latest
from idrl.train.loop import default_run_dir

ALGOS = ("idrl", "idrl-noaux", "dac", "airl", "bc", "bc-aug")
BACKENDS = ("local", "ray")
POLL_S = 10.0  # how often the progress bar reads the running cells' folders
# Under a time limit a cell starts only if this quantile of its kind's wall times fits in the time
# left: the median would let half of those started overrun (their wall times spread by 2x here).
FIT_QUANTILE = 0.75
SAME_CPU = 3  # filed runs of a kind on this CPU that are enough to cost it by them alone


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs; read from YAML, every key optional but `tasks` and `delays`."""

    tasks: tuple[str, ...]
    delays: tuple[int, ...]
    demos: tuple[int | None, ...] = (100,)  # None: every trajectory of the dataset
    algos: tuple[str, ...] = ("idrl",)
    seeds: tuple[int, ...] = (0,)
    dataset: str = "idrl/{task}-d{delay}-expert-v0"  # {task} is the task id in lower case
    # a missing dataset: "manifest" makes a standard one (`idrl datasets make`), "random:N" collects
    # N random-policy episodes (tiny sweeps, tests), "none" fails the sweep
    make: str = "manifest"
    steps: int | None = None  # environment steps (bc: updates); None: the defaults
    runs: str = "runs"
    results: str = "results"
    idrl: dict[str, Any] = field(default_factory=dict)  # IDRLConfig fields for idrl, idrl-noaux and dac
    bc: dict[str, Any] = field(default_factory=dict)  # BCConfig fields for bc and bc-aug
    airl: dict[str, Any] = field(default_factory=dict)  # AIRLConfig fields (nested ppo / disc included)

    @staticmethod
    def load(path: str | Path) -> SweepSpec:
        path = Path(path)
        try:
            raw = yaml.safe_load(path.read_text()) or {}
        except OSError as err:
            raise IdrlError(f"cannot read the sweep spec {path}: {err.strerror}") from None
        except yaml.YAMLError as err:  # PyYAML's message spans lines: keep its problem and its place
            mark = getattr(err, "problem_mark", None)
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            raise IdrlError(
                f"{path} is not valid YAML: {getattr(err, 'problem', None) or err}{where}"
            ) from None
        known = set(SweepSpec.__dataclass_fields__)
        unknown = sorted(set(raw) - known)
        if unknown:
            raise IdrlError(
                f"{path}: unknown keys {', '.join(unknown)}; the keys are {', '.join(sorted(known))}"
            )
        if "tasks" not in raw or "delays" not in raw:
            raise IdrlError(f"{path}: a sweep needs `tasks` and `delays` lists")
        lists = ("tasks", "delays", "demos", "algos", "seeds")
        fields = {k: tuple(v if isinstance(v, list) else [v]) if k in lists else v for k, v in raw.items()}
        spec = SweepSpec(**fields)
        bad = sorted(set(spec.algos) - set(ALGOS))
        if bad:
            raise IdrlError(f"{path}: unknown algos {', '.join(bad)}; choose from {', '.join(ALGOS)}")
        check_grid(spec, path)
        check_settings(spec, path)
        return spec


def check_grid(spec: SweepSpec, path: Path) -> None:
    """Unknown tasks, negative delays, demonstration counts below 1 and negative seeds stop the sweep
    before it starts (a 0 count would otherwise have read as "all")."""
    try:
        for task in spec.tasks:
            check_env_id(task)
        for delay in spec.delays:
            check_delay(delay)
    except IdrlError as err:
        raise IdrlError(f"{path}: {err}") from None
    for key, low, allowed in (("demos", 1, "positive integers or null (every trajectory)"),
                              ("seeds", 0, "non-negative integers")):  # fmt: skip
        for value in getattr(spec, key):
            if key == "demos" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise IdrlError(f"{path}: {key} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class Cell:
    task: str
    delay: int
    demos: int | None
    algo: str
    seed: int
    dataset: str

    @property
    def name(self) -> str:
        return f"{self.algo} {self.task} D={self.delay} n={self.demos or 'all'} s={self.seed}"


def cells(spec: SweepSpec) -> list[Cell]:
    """The grid, seed-major: a sweep stopped part way has every setting's first seeds, not all seeds
    of the first settings."""
    grid = itertools.product(spec.seeds, spec.tasks, spec.delays, spec.demos, spec.algos)
    return [Cell(t, d, n, a, s, spec.dataset.format(task=t.lower(), delay=d)) for s, t, d, n, a in grid]


def _run_dir(spec: SweepSpec, cell: Cell) -> Path:
    """The cell's run folder: `idrl train`'s default for the same run (bf16 ones apart)."""
    bf16 = cell.algo not in ("airl", "bc", "bc-aug") and bool(spec.idrl.get("bf16"))
    return default_run_dir(spec.runs, cell.algo, cell.dataset, cell.demos, cell.seed, bf16)


def _held(spec: SweepSpec, cell: Cell) -> bool:
    """Whether a live process (a second sweep, an `idrl train`) trains the cell now: left to it."""
    return holder(_run_dir(spec, cell)) is not None


def _filed(spec: SweepSpec, cell: Cell) -> Path:
    folder = _run_dir(spec, cell)
    return Path(spec.results) / "runs" / folder.relative_to(spec.runs) / "eval.json"  # as `archive` files it


def prepare_datasets(
    spec: SweepSpec, progress: bool = True, log: Callable[[str], None] | None = None
) -> None:
    """Make every dataset the grid needs, once, before cells start (so that no two cells race). A
    standard one that does not match the manifest's checksum is used as made, with a line to `log`
    saying why (its runs record the checksum they learnt from)."""
    from idrl.data.loader import resolve_dataset

    for dataset, task, delay in sorted({(c.dataset, c.task, c.delay) for c in cells(spec)}):
        try:
            resolve_dataset(dataset)
            continue
        except IdrlError:
            if spec.make == "none":
                raise
        if spec.make == "manifest":
            from idrl.data.manifest import find_entry, make, why_it_differs

            entry = find_entry(dataset)  # as recorded: a mismatch is explained by what it was made with
            _, checksum, matches = make(dataset, progress=progress)
            if matches is False and log is not None:
                log(f"made {dataset} ({checksum}): {why_it_differs(entry)}")
        elif spec.make.startswith("random:"):
            from idrl.data.collect import CollectConfig, collect

            n = int(spec.make.split(":", 1)[1])
            collect(CollectConfig(env_id=task, delay=delay, n_episodes=n, policy="random", dataset_id=dataset),
                    progress=progress)  # fmt: skip
        else:
            raise IdrlError(f"make must be manifest, random:N or none, got {spec.make!r}")


def cell_run(spec: SweepSpec, cell: Cell) -> tuple[Callable[..., Any], Any]:
    """The trainer of a cell and the config it trains with (built here, so bad settings fail here)."""
    if cell.algo == "airl":
        from idrl.train.airl import AIRLConfig, train_airl
        from idrl.train.discriminator import DiscriminatorConfig
        from idrl.train.ppo import PPOConfig

        extra = _overrides(spec.airl, {"ppo": PPOConfig, "disc": DiscriminatorConfig})
        config = AIRLConfig(
            dataset=cell.dataset, n_traj=cell.demos, seed=cell.seed, steps=spec.steps, **extra
        )
        return train_airl, config
    if cell.algo in ("bc", "bc-aug"):
        from idrl.train.bc import BCConfig, train_bc

        steps = {} if spec.steps is None else {"max_updates": spec.steps}
        config = BCConfig(dataset=cell.dataset, augmented=cell.algo == "bc-aug", n_traj=cell.demos,
                          seed=cell.seed, **{**spec.bc, **steps})  # fmt: skip
        return train_bc, config
    from idrl.train.adsac import ADSACConfig
    from idrl.train.discriminator import DiscriminatorConfig
    from idrl.train.idrl_trainer import IDRLConfig, train_idrl

    extra = _overrides(spec.idrl, {"adsac": ADSACConfig, "disc": DiscriminatorConfig})
    config = IDRLConfig(dataset=cell.dataset, algo=cell.algo, n_traj=cell.demos, seed=cell.seed,
                        steps=spec.steps, **extra)  # fmt: skip
    return train_idrl, config


def check_settings(spec: SweepSpec, path: Path) -> None:
    """Build one cell's config per algorithm, so that a bad trainer setting stops the sweep before it
    starts, with one line, rather than failing every cell."""
    for cell in {c.algo: c for c in cells(spec)}.values():
        try:
            cell_run(spec, cell)
        except (IdrlError, TypeError, ValueError, AttributeError) as err:  # TypeError: an unknown field
            raise IdrlError(f"{path}: bad settings for {cell.algo}: {err}") from None


class CellStopped(Exception):
    """A cell stopped at the sweep's time limit, checkpointed (bc: to start afresh): not a crash."""


class CellInterrupted(Exception):
    """A cell stopped by a Ctrl-C or a kill (of the sweep, or of its worker), checkpointed at its
    episode's end (an Exception, not a KeyboardInterrupt: Ray reads that as a cancelled task)."""


def run_cell(spec: SweepSpec, cell: Cell, deadline: float | None = None, stop_flag: Any = None) -> str:
    """Train (or resume, or only file) one cell, then file it; runs in a worker process. At
    `deadline` (time.time()) training stops as at Ctrl-C and the cell raises CellStopped; once the
    sweep's `stop_flag` (a Ray task's `_StopFlag`) is set, or at a signal, it raises CellInterrupted."""
    import torch

    from idrl import interrupt
    from idrl.experiments.report import archive, snapshot

    _pin_code()
    interrupt.install(clear=False)  # Ctrl-C reaches the workers too: each checkpoints at its episode's end
    if stop_flag is not None:
        _stop_once(functools.partial(_wait_for, stop_flag))
    torch.set_num_threads(1)
    folder, filed = _run_dir(spec, cell), _filed(spec, cell)
    if filed.exists():  # filed since the sweep started (by a second sweep, say)
        return str(filed.parent)
    if not (folder / "result.json").exists():
        train, config = cell_run(spec, cell)  # bc writes no checkpoint, so it always starts afresh
        timer = (
            None if deadline is None else threading.Timer(max(0.0, deadline - time.time()), interrupt.request)
        )
        if timer is not None:
            timer.daemon = True
            timer.start()
        try:
            train(config, folder, resume=(folder / "checkpoint.pt").exists(), progress=False)
        except KeyboardInterrupt:
            if cell.algo not in ("bc", "bc-aug") and (folder / "checkpoint.pt").exists():
                with contextlib.suppress(IdrlError):  # no evaluation yet: nothing to show
                    snapshot(folder, Path(spec.results))  # its curve so far, for the report
            if deadline is not None and time.time() >= deadline:
                raise CellStopped(cell.name) from None
            raise CellInterrupted(cell.name) from None
        finally:
            if timer is not None:
                timer.cancel()
    return str(archive(folder, Path(spec.results)))  # its evaluation waits for a limit reached now


def _pin_code() -> None:
    """Import every trainer and read the commit (cached for the process) together, at a worker's
    first cell: a worker runs many cells, and a trainer first imported at a later cell would be the
    code of a later commit under the first cell's recorded one."""
    import idrl.train.airl
    import idrl.train.bc
    import idrl.train.idrl_trainer  # noqa: F401 - imported for their code, not their names

    git_commit()


def _overrides(fields: dict[str, Any], nested: dict[str, type]) -> dict[str, Any]:
    """A spec's config fields for one trainer, its nested configs (`nested`: field -> class) built."""
    out = dict(fields)
    for key, cls in nested.items():
        if key in out and not isinstance(out[key], dict):
            raise IdrlError(f"{key} must be a mapping of {cls.__name__} fields, got {out[key]!r}")
    out.update({k: cls(**_tuples(out[k])) for k, cls in nested.items() if k in out})
    return out


def _tuples(fields: dict[str, Any]) -> dict[str, Any]:
    """YAML lists as the tuples the config dataclasses hold."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}


def cell_progress(folder: Path) -> float:
    """The share of its budget a run in `folder` has done, 0 to 1: the last step in its metrics.jsonl
    over the `steps` (bc: `max_updates`) of its config.json; 1 once it has a result.json; 0 while
    either file is missing or unreadable (a line being written is skipped)."""
    if (folder / "result.json").exists():
        return 1.0
    budget, step = run_budget(folder), last_step(folder)
    return 0.0 if not budget or step is None else min(1.0, max(0.0, step / budget))


def run_budget(folder: Path) -> int | None:
    """The `steps` (bc: `max_updates`) of a run folder's config.json; None where it is missing or
    unreadable."""
    try:
        config = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return None
    return config.get("steps") or config.get("max_updates")


class SweepProgress:
    """The sweep's bar, in cells: a cell under way counts by the share of its budget done (read from
    its run folder), so the rate and the ETA move between the ends of hours-long cells; a cell
    counts as running while its share grew in the last `active_s` seconds."""

    def __init__(self, spec: SweepSpec, todo: list[Cell], enabled: bool, active_s: float = 300.0) -> None:
        self.spec, self.enabled, self.active_s = spec, enabled, active_s
        self.share = {c: cell_progress(_run_dir(spec, c)) if enabled else 0.0 for c in todo}
        self.grew = dict.fromkeys(todo, -active_s)  # time.monotonic() of each cell's last growth
        self.bar = tqdm(total=len(todo), initial=sum(self.share.values()), unit="cell", desc="sweep",
                        smoothing=0, disable=not enabled,
                        bar_format="{desc}: {percentage:3.0f}%|{bar:20}| {n:.2f}/{total:.0f} cells [{elapsed}<{remaining}{postfix}]")  # fmt: skip

    def refresh(self, ended: set[Cell], report: SweepReport) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        for cell, share in self.share.items():
            new = 1.0 if cell in ended else max(share, cell_progress(_run_dir(self.spec, cell)))
            if new > share:
                self.share[cell], self.grew[cell] = new, now
        running = sum(1 for c in self.share if c not in ended and now - self.grew[c] < self.active_s)
        self.bar.update(sum(self.share.values()) - self.bar.n)
        self.bar.set_postfix_str(f"done={len(report.done)} running={running} failed={len(report.failed)}")

    def note(self, line: str, log: Callable[[str], None] | None) -> None:
        """One timestamped event line through `log`, written above the bar (which stays whole)."""
        if log is None:
            return
        with tqdm.external_write_mode() if self.enabled else contextlib.nullcontext():
            log(f"{time.strftime('%H:%M:%S')} {line}")

    def close(self) -> None:
        self.bar.close()


@dataclass
class SweepReport:
    done: list[str] = field(default_factory=list)  # filed now
    skipped: list[str] = field(default_factory=list)  # filed before
    failed: dict[str, str] = field(default_factory=dict)  # cell -> its last error
    elsewhere: list[str] = field(default_factory=list)  # trained by another process (another sweep, say)
    filed_elsewhere: list[str] = field(default_factory=list)  # of those, filed by it before this sweep ended
    stopped: list[str] = field(default_factory=list)  # stopped at the time limit, to resume
    deferred: list[str] = field(default_factory=list)  # not started: would not have fitted in the time left


def next_cell(queue: list[Cell], cost: Callable[[Cell], float | None], left_s: float | None) -> Cell | None:
    """The first cell of `queue` that fits in `left_s` seconds (None: no limit) by its `cost`; a cell
    of a kind with nothing filed to cost it by is started (the limit stops it if need be)."""
    if left_s is None:
        return queue[0] if queue else None
    if left_s <= 0:
        return None
    return next((c for c in queue if (need := cost(c)) is None or need <= left_s), None)


def sweep(
    spec: SweepSpec,
    backend: str = "local",
    workers: int = 2,
    retries: int = 1,
    address: str | None = None,
    progress: bool = True,
    time_limit_s: float | None = None,
    log: Callable[[str], None] | None = None,
) -> SweepReport:
    """Run every cell not filed yet; a failing cell is retried `retries` times, the others go on.
    With `time_limit_s`, cells start only while they fit in the time left and stop at the limit.
    `log` gets a timestamped line as each cell starts and ends (a batch job's log, bar or not)."""
    if backend not in BACKENDS:
        raise IdrlError(f"--backend must be local or ray, got {backend!r}")
    if workers < 1 or retries < 0:
        raise IdrlError(f"--workers must be at least 1 and --retries at least 0, got {workers} and {retries}")
    if time_limit_s is not None and time_limit_s <= 0:
        raise IdrlError(f"--time-limit must be positive, got {time_limit_s:g} s")
    deadline = None if time_limit_s is None else time.time() + time_limit_s
    report, todo = SweepReport(), []
    for cell in cells(spec):
        if _filed(spec, cell).exists():
            report.skipped.append(cell.name)
        else:
            todo.append(cell)
    if not todo:
        return report
    prepare_datasets(spec, progress=progress, log=log)
    pool = (LocalBackend if backend == "local" else RayBackend)(spec, workers, address)
    attempts, ended, queue, pending, started = dict.fromkeys(todo, 0), set(), list(todo), {}, {}
    cost = CellCosts(spec, FIT_QUANTILE)
    bar = SweepProgress(spec, todo, progress)
    stopping = False  # a first Ctrl-C or kill: no cell is handed out, the running ones checkpoint
    try:
        while True:  # cells are handed out as slots free, so that each is judged by the time then left
            try:
                while not stopping and len(pending) < pool.slots:
                    cell = next_cell(queue, cost, None if deadline is None else deadline - time.time())
                    if cell is None:
                        break
                    queue.remove(cell)
                    if _held(spec, cell):  # ends as one claimed after the hand-out would
                        ended.add(cell)
                        bar.note(_settle(spec, cell, FolderInUse(cell.name), False, "", report), log)
                        continue
                    share = cell_progress(_run_dir(spec, cell))
                    need = None if deadline is None else cost(cell)
                    resumed = f" (resumed at {share:.0%})" if share else ""
                    costed = (
                        "" if need is None else f" (about {need / 60:.0f} min by the filed runs of its kind)"
                    )
                    bar.note(f"started: {cell.name}{resumed}{costed}", log)
                    pending[pool.submit(cell, deadline)] = cell
                    started[cell] = time.monotonic()
                if not pending:
                    break
                for handle, error in pool.finished(list(pending), timeout=POLL_S):
                    cell = pending.pop(handle)
                    attempts[cell] += 1
                    crashed = error is not None and not isinstance(error, _ENDS)
                    retry = crashed and attempts[cell] <= retries and not stopping
                    took = f"{(time.monotonic() - started[cell]) / 60:.0f} min"
                    bar.note(_settle(spec, cell, error, retry, took, report), log)
                    if retry:
                        queue.insert(0, cell)
                        continue
                    ended.add(cell)
                    if isinstance(error, CellInterrupted | KeyboardInterrupt) and not stopping:
                        # its worker alone was interrupted, and would stop each cell it is handed
                        # next: the sweep stops with it
                        raise KeyboardInterrupt
                bar.refresh(ended, report)
            except KeyboardInterrupt:
                if stopping:  # a second one: at once
                    raise
                stopping = True
                pool.stop()
                bar.note(
                    f"interrupted: {len(pending)} running cell(s) stop at their episode's end, with a "
                    "checkpoint (interrupt again to stop at once)",
                    log,
                )
    finally:
        bar.close()
        pool.close()
    if stopping:
        raise KeyboardInterrupt
    report.deferred = [c.name for c in queue]
    # the cells left to other processes that those filed meanwhile (only theirs are read again)
    report.filed_elsewhere = [c.name for c in todo if c.name in report.elsewhere and _filed(spec, c).exists()]
    report.elsewhere = [n for n in report.elsewhere if n not in report.filed_elsewhere]
    return report


_ENDS = (FolderInUse, CellStopped, CellInterrupted, KeyboardInterrupt)  # ends that are not crashes


def _settle(
    spec: SweepSpec, cell: Cell, error: BaseException | None, retry: bool, took: str, report: SweepReport
) -> str:
    """Record a cell that ended (`error`: None, or why not) in `report`, as the line to log: filed,
    stopped (with a checkpoint, to resume), in use elsewhere (claimed by another process after it
    was handed out), crashed and to `retry`, or failed."""
    if isinstance(error, FolderInUse):
        report.elsewhere.append(cell.name)
        return f"in use elsewhere: {cell.name}"
    if isinstance(error, CellStopped | CellInterrupted | KeyboardInterrupt):
        report.stopped.append(cell.name)
        why = "at the time limit" if isinstance(error, CellStopped) else "by the interrupt"
        share = cell_progress(_run_dir(spec, cell))
        return f"stopped {why}: {cell.name} ({took}, checkpointed at {share:.0%})"
    if error is None:
        report.done.append(cell.name)
        evaluation = json.loads(_filed(spec, cell).read_text())
        mean, std = evaluation["return_mean"], evaluation["return_std"]
        return f"filed: {cell.name}: {mean:.2f} +- {std:.2f} ({took})"
    if retry:
        return f"crashed, to retry: {cell.name}: {_error_text(error)}"
    report.failed[cell.name] = _error_text(error)
    return f"failed: {cell.name}: {report.failed[cell.name]}"


def _error_text(error: BaseException) -> str:
    return "".join(traceback.format_exception_only(error)).strip()


def _start_worker(event: Any) -> None:
    """A worker's set-up: a first signal, reaching it in a cell or between two, only requests a stop
    (`interrupt.cooperate`), and so does the sweep's `event` (a `kill` of the sweep alone reaches no
    worker; a Ctrl-C reaches them all, and sets the stop twice)."""
    from idrl import interrupt

    interrupt.cooperate()
    _stop_once(event.wait)


def _stop_once(wait: Callable[[], object]) -> None:
    """Watch, in a thread, for the sweep's stop: once `wait` returns, this process's cell stops
    as at a first Ctrl-C."""
    from idrl import interrupt

    def watch() -> None:
        wait()
        interrupt.request()

    threading.Thread(target=watch, daemon=True).start()


class LocalBackend:
    """A pool of worker processes on this machine (spawned: each imports torch afresh, one thread)."""

    def __init__(self, spec: SweepSpec, workers: int, address: str | None) -> None:
        context = get_context("spawn")
        self.spec, self.slots, self.stopped = spec, workers, context.Event()
        self.pool = ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_start_worker, initargs=(self.stopped,)
        )

    def submit(self, cell: Cell, deadline: float | None) -> Future:
        return self.pool.submit(run_cell, self.spec, cell, deadline)

    def finished(
        self, handles: list[Future], timeout: float
    ) -> Iterator[tuple[Future, BaseException | None]]:
        """The cells that end within `timeout` seconds (none, if none does)."""
        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        for future in done:
            yield future, future.exception()

    def stop(self) -> None:
        """Ask the running cells to stop at their episode's end (then wait for them)."""
        self.stopped.set()

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _StopFlag:
    """A Ray actor holding a sweep's stop: its tasks wait on it (async: many waits, then one set)."""

    def __init__(self) -> None:
        self.event = asyncio.Event()

    async def set(self) -> None:
        self.event.set()

    async def wait(self) -> None:
        await self.event.wait()


def _wait_for(flag: Any) -> None:
    """Wait until a sweep's `_StopFlag` is set, or gone with its sweep."""
    import ray

    with contextlib.suppress(ray.exceptions.RayError):
        ray.get(flag.wait.remote())


class RayBackend:
    """One Ray task per cell, on a local Ray started here (`workers` CPUs) or on a cluster (`address`)."""

    def __init__(self, spec: SweepSpec, workers: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise IdrlError("--backend ray needs Ray: pip install 'idrl[ray]'") from None
        self.ray, self.spec, self.started = ray, spec, not ray.is_initialized()
        if self.started:
            # Ray starts its workers at nice 15; here the cells are the work, not a background chore
            # (at 15, beside other busy processes, a worker took 50 s to import torch)
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                     log_to_driver=False)  # fmt: skip
        self.task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        self.flag = ray.remote(num_cpus=0)(_StopFlag).remote()  # the sweep's stop, for its tasks
        # cells at once: one per CPU, of this Ray or of the cluster joined
        self.slots = (
            workers if self.started and not address else int(ray.cluster_resources().get("CPU", workers))
        )

    def submit(self, cell: Cell, deadline: float | None) -> Any:
        return self.task.remote(self.spec, cell, deadline, self.flag)

    def finished(self, handles: list[Any], timeout: float) -> Iterator[tuple[Any, BaseException | None]]:
        done, _ = self.ray.wait(handles, num_returns=1, timeout=timeout)
        for ref in done:
            try:
                self.ray.get(ref)
                yield ref, None
            except Exception as err:  # a crashed cell: reported and retried, the others go on
                yield ref, err

    def stop(self) -> None:
        """Ask the running cells to stop at their episode's end (then wait for them)."""
        self.flag.set.remote()

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()


def cell_state(spec: SweepSpec, cell: Cell) -> str:
    """Where a cell stands, in words: filed (with its return on the report seeds), finished but not
    filed, under way (share of its budget, latest validation return) or not started."""
    filed, folder = _filed(spec, cell), _run_dir(spec, cell)
    if filed.exists():
        evaluation = json.loads(filed.read_text())
        return f"filed: {evaluation['return_mean']:.2f} +- {evaluation['return_std']:.2f}"
    if (folder / "result.json").exists():
        return "finished, not filed yet"
    share = cell_progress(folder)
    if not share:
        return "not started"
    validation = latest(folder, "eval/return")
    return (
        f"under way: {100 * share:.0f}%"
        + ("" if validation is None else f", latest validation {validation:.2f}")
        + f", {activity(folder)}"
    )


def wall_on(result: dict[str, Any], cpu: str) -> float | None:
    """A filed run's wall seconds as if it had trained on `cpu` alone. Where its `segments` show a
    stretch on another CPU, those on `cpu` scaled to all its steps; else its wall time if it
    finished on `cpu` (a stretch checkpointed before segments names no CPU: taken to be that one).
    None: none of it is known to have run there."""
    segments = result.get("segments", [])
    if all(s.get("cpu") in (None, cpu) for s in segments):
        return result["wall_s"] if result.get("hardware", {}).get("cpu") == cpu else None
    there = [s for s in segments if s.get("cpu") == cpu]
    done = sum(s["steps"][1] - s["steps"][0] for s in there)
    return sum(s["wall_s"] for s in there) * result["steps"] / done if done else None


class CellCosts:
    """The wall seconds a cell still needs: the `quantile` of the wall times of the filed runs of its
    algorithm and task (any delay or demonstration count), each scaled from its own budget of steps
    (bc: updates) to the cell's, less the share of the cell's budget done; None
    where nothing of its kind is filed to cost it by. Where SAME_CPU runs or more of its kind trained
    on this machine's CPU (`cpu`), only those count, each at its wall time there (`wall_on`: a run
    resumed across machines by its segments on this CPU): one CPU here ran the same cells up to
    1.5x slower than another, and a cost from the faster one let cells start that the time limit
    then stopped."""

    def __init__(self, spec: SweepSpec, quantile: float = 0.5, cpu: str | None = None) -> None:
        self.spec, self.quantile = spec, quantile
        self.cpu = str(hardware()["cpu"]) if cpu is None else cpu
        self.walls: dict[tuple[str, str], list[float]] = {}

    def kind(self, cell: Cell) -> tuple[str, str]:
        """The (algorithm folder, task) a cell is costed by (idrl+bf16 apart from idrl)."""
        return _run_dir(self.spec, cell).relative_to(self.spec.runs).parts[0], cell.task

    def __call__(self, cell: Cell) -> float | None:
        key = self.kind(cell)
        if key not in self.walls:
            budget = cell_run(self.spec, cell)[1].budget(cell.task)
            results = [  # each with the factor from its budget to this cell's
                (r, budget / b if (b := run_budget(p.parent)) else 1.0)
                for p in (Path(self.spec.results) / "runs" / key[0]).glob("*/*/result.json")
                if (r := json.loads(p.read_text())).get("env_id") == cell.task and "wall_s" in r
            ]
            here = [w * f for r, f in results if (w := wall_on(r, self.cpu)) is not None]
            self.walls[key] = sorted(here if len(here) >= SAME_CPU else [r["wall_s"] * f for r, f in results])
        walls = self.walls[key]
        if not walls:
            return None
        return walls[min(len(walls) - 1, int(self.quantile * len(walls)))] * (
            1 - cell_progress(_run_dir(self.spec, cell))
        )


def hours_left(spec: SweepSpec, grid: list[Cell]) -> tuple[float, list[str]]:
    """CPU-hours the unfiled cells of `grid` still need, each at the median of its kind (`CellCosts`);
    and the (algorithm, task) pairs with no filed run to cost them by."""
    cost, total, unknown = CellCosts(spec), 0.0, set()
    for cell in grid:
        if _filed(spec, cell).exists():
            continue
        need = cost(cell)
        if need is None:
            unknown.add(" ".join(cost.kind(cell)))
        else:
            total += need / 3600
    return total, sorted(unknown)


def plan(spec: SweepSpec, workers: int, time_limit_s: float) -> list[tuple[Cell, float | None]]:
    """The cells a sweep with this limit would start, in order, each with the time it would start
    at (seconds from the sweep's start), as the sweep chooses them (`next_cell`) and with their
    costs at FIT_QUANTILE; a cell of a kind with nothing filed is taken to hold its slot to the
    limit. None for a start: the cell is not costed. A cell another live process trains is left
    to it, as the sweep leaves it (`FolderInUse`)."""
    cost = CellCosts(spec, FIT_QUANTILE)
    queue = [c for c in cells(spec) if not _filed(spec, c).exists() and not _held(spec, c)]
    free, started = [0.0] * workers, []
    while queue:
        slot = min(range(workers), key=free.__getitem__)
        cell = next_cell(queue, cost, time_limit_s - free[slot])
        if cell is None:  # the slot that frees first has the most time left: none fits anywhere
            break
        queue.remove(cell)
        need = cost(cell)
        started.append((cell, free[slot]))
        free[slot] = time_limit_s if need is None else free[slot] + need
    return started


def describe(spec: SweepSpec, workers: int = 1, time_limit_s: float | None = None) -> str:
    """The spec as the sweep reads it (for --dry-run), and its cells with where each stands; with a
    time limit, the cells a sweep on `workers` would start within it (`plan`)."""
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(spec).items()}
    grid = cells(spec)
    states = [cell_state(spec, c) for c in grid]
    counts = {
        k: sum(s.startswith(k) for s in states) for k in ("filed", "finished", "under way", "not started")
    }
    summary = ", ".join(f"{v} {k}" for k, v in counts.items() if v)
    lines = [
        yaml.safe_dump(plain, sort_keys=False).rstrip(),
        f"# {len(grid)} cell{'' if len(grid) == 1 else 's'} ({summary}):",
    ]
    hours, unknown = hours_left(spec, grid)
    unfiled = Counter(c.algo for c in grid if not _filed(spec, c).exists())
    by_algo = ", ".join(f"{algo} {n}" for algo, n in unfiled.items())
    left = [f"{unfiled.total()} cell{'' if unfiled.total() == 1 else 's'} ({by_algo})"] if unfiled else []
    if hours:
        left.append(
            f"about {hours:.1f} CPU-hours (each cell at the median wall time of the filed runs of its "
            f"algorithm and task, on this CPU where {SAME_CPU} or more are)"
        )
    if unknown:
        left.append(f"not costed, nothing filed yet: {', '.join(unknown)}")
    if left:
        lines.append("# left: " + "; ".join(left))
    lines += [f"#   {c.name} ({state})" for c, state in zip(grid, states, strict=True)]
    if time_limit_s is not None:
        starts = plan(spec, workers, time_limit_s)
        held = sum(_held(spec, c) for c in grid if not _filed(spec, c).exists())
        lines.append(
            f"# within {time_limit_s / 3600:.2f} h on {workers} worker{'' if workers == 1 else 's'}, "
            f"{len(starts)} cell{'' if len(starts) == 1 else 's'} would start (costed at the "
            f"{FIT_QUANTILE:.0%} quantile of the filed wall times of their kind"
            + (f"; {held} in training elsewhere left to those processes" if held else "")
            + "):"
        )
        lines += [f"#   at {t / 60:.0f} min: {c.name}" for c, t in starts]
    return "\n".join(lines)
