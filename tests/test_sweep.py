"""`idrl sweep`: a 2 x 2 grid of tiny cells on both backends, resumption, crashed cells, bad specs."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from idrl_cli.main import main
from test_collect import refused

from idrl.experiments.sweep import (
    FIT_QUANTILE,
    CellCosts,
    LocalBackend,
    SweepProgress,
    SweepReport,
    SweepSpec,
    _filed,
    _run_dir,
    cell_progress,
    cell_state,
    cells,
    hours_left,
    next_cell,
    plan,
    run_cell,
    sweep,
    wall_on,
)
from idrl.fileutil import OWNER, FolderInUse
from idrl.train.loop import default_run_dir

TINY = {
    "tasks": ["Pendulum-v1"],
    "delays": [2, 3],
    "demos": [3],
    "algos": ["idrl", "bc"],
    "seeds": [0],
    "dataset": "test/{task}-d{delay}-random-v0",
    "make": "random:4",
    "steps": 120,
    "idrl": {
        "eval_every": 120, "eval_episodes": 1, "checkpoint_every": 60,
        "adsac": {"hidden": [32, 32], "learning_starts": 40, "batch_size": 16, "buffer_size": 1000},
        "disc": {"hidden": [32, 32]},
    },
    "bc": {"hidden": [32, 32], "check_every": 40, "eval_episodes": 1, "batch_size": 32},
}  # fmt: skip


def write_spec(tmp_path: Path, **changes: object) -> Path:
    raw = {**TINY, "runs": str(tmp_path / "runs"), "results": str(tmp_path / "results"), **changes}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def filed(spec: SweepSpec) -> list[Path]:
    return sorted(Path(spec.results).glob("runs/*/*/*/eval.json"))


def test_local_grid_runs_then_resumes_without_redoing(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path))
    assert len(cells(spec)) == 4
    assert [c.seed for c in cells(replace(spec, seeds=(0, 1)))] == [0] * 4 + [1] * 4  # seed-major
    bf16 = replace(spec, idrl={"bf16": True})
    assert [_filed(bf16, c).parts[-4] for c in cells(spec)] == [
        c.algo + "+bf16" * (c.algo == "idrl") for c in cells(spec)
    ]
    # One cell was stopped after its first checkpoint: a checkpoint, no result.
    idrl_cell = next(c for c in cells(spec) if c.algo == "idrl" and c.delay == 2)
    stopped = default_run_dir(spec.runs, idrl_cell.algo, idrl_cell.dataset, idrl_cell.demos, idrl_cell.seed)
    first = sweep(
        SweepSpec(**{**spec.__dict__, "algos": ("idrl",), "delays": (2,), "steps": 60}), progress=False
    )
    assert first.done == [idrl_cell.name]
    for leftover in ("result.json",):
        (stopped / leftover).unlink()
    for f in filed(spec):
        f.unlink()
    state = cell_state(spec, idrl_cell)
    assert state.startswith("under way: ") and "latest validation" in state and state.endswith(", stopped")
    (stopped / OWNER).write_text(f"{socket.gethostname()} {os.getpid()}")  # as while it trains
    assert cell_state(spec, idrl_cell).endswith(
        f", running in process {os.getpid()} on {socket.gethostname()}"
    )
    (stopped / OWNER).unlink()
    assert {cell_state(spec, c) for c in cells(spec) if c != idrl_cell} == {"not started"}

    report = sweep(spec, workers=2, progress=False)
    assert sorted(report.done) == sorted(c.name for c in cells(spec)) and not report.failed
    assert len(filed(spec)) == 4
    result = json.loads((stopped / "result.json").read_text())
    assert result["steps"] == 120  # resumed from the 60-step checkpoint and carried on to the budget
    stamps = {f: f.stat().st_mtime_ns for f in filed(spec)}
    again = sweep(spec, progress=False)
    assert again.done == [] and len(again.skipped) == 4
    assert all(cell_state(spec, c).startswith("filed: ") for c in cells(spec))
    assert {f: f.stat().st_mtime_ns for f in filed(spec)} == stamps  # nothing redone
    _filed(spec, idrl_cell).unlink()
    assert cell_state(spec, idrl_cell) == "finished, not filed yet"


def test_the_bar_counts_cells_by_the_share_of_their_budget_done(capsys, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert cell_progress(run) == 0.0  # nothing yet
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"steps": 200}))
    (run / "metrics.jsonl").write_text(
        '{"step": 20, "a": 1}\n{"step": 50, "b": 2}\n{"step": 6'
    )  # a line being written
    assert cell_progress(run) == 0.25
    (run / "config.json").write_text(json.dumps({"max_updates": 40}))  # bc's budget
    assert cell_progress(run) == 1.0
    (run / "config.json").write_text(json.dumps({"steps": 1000}))
    (run / "result.json").write_text("{}")
    assert cell_progress(run) == 1.0  # finished

    spec = SweepSpec.load(write_spec(tmp_path))
    todo = cells(spec)
    first, second = (_run_dir(spec, c) for c in todo[:2])
    for folder, step in ((first, 30), (second, 0)):
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(json.dumps({"steps": 120}))
        (folder / "metrics.jsonl").write_text(json.dumps({"step": step}) + "\n")
    bar = SweepProgress(spec, todo, enabled=True)
    assert bar.bar.n == 0.25  # a resumed cell's share counts from the start, not in the rate
    (second / "metrics.jsonl").write_text(json.dumps({"step": 60}) + "\n")
    bar.refresh(ended={todo[3]}, report=SweepReport(done=[todo[3].name]))
    assert bar.bar.n == 0.25 + 0.5 + 1.0
    assert bar.bar.postfix == "done=1 running=1 failed=0"  # only the cell that grew is running
    bar.close()
    assert "1.75/4 cells" in capsys.readouterr().err


def test_ray_backend_runs_the_grid(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    spec = SweepSpec.load(write_spec(tmp_path))
    report = sweep(spec, backend="ray", workers=2, progress=False)
    assert sorted(report.done) == sorted(c.name for c in cells(spec)) and not report.failed
    assert len(filed(spec)) == 4


def test_a_crashing_cell_is_retried_and_reported_while_the_others_finish(capsys, tmp_path: Path) -> None:
    path = write_spec(tmp_path, demos=[3, 99], delays=[2], algos=["bc"])  # 99 > the 4 episodes there
    code = main(["sweep", str(path), "--quiet", "--retries", "1"])
    out, err = capsys.readouterr()
    assert code == 2 and "1 filed now" in out and "1 failed" in out
    assert "failed: bc Pendulum-v1 D=2 n=99 s=0" in err and "--n-traj must be between 1 and 4" in err
    assert len(filed(SweepSpec.load(path))) == 1


def test_bad_specs_are_refused(capsys, tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks: [Pendulum-v1]\n")
    refused(capsys, "sweep", str(bad), match="needs `tasks` and `delays`")
    bad.write_text("tasks: [Pendulum-v1]\ndelays: [2]\nalgo: [idrl]\n")
    refused(capsys, "sweep", str(bad), match="unknown keys algo")
    bad.write_text("tasks: [Pendulum-v1]\ndelays: [2]\nalgos: [gail]\n")
    refused(capsys, "sweep", str(bad), match="unknown algos gail")
    for grid, match in [("tasks: [Nope-v9]\ndelays: [2]", "unknown environment 'Nope-v9'"),
                        ("tasks: [Pendulum-v1]\ndelays: [-1]", "delay must be a non-negative integer"),
                        ("tasks: [Pendulum-v1]\ndelays: [2]\ndemos: [0]", "demos must be positive integers"),
                        ("tasks: [Pendulum-v1]\ndelays: [2]\nseeds: [-1]", "seeds must be non-negative"),
                        ("tasks: [Pendulum-v1\n", "is not valid YAML: expected ',' or ']'")]:  # fmt: skip
        bad.write_text(grid + "\n")
        refused(capsys, "sweep", str(bad), "--dry-run", match=match)
    for settings, match in [("idrl: {bogus: 1}", "unexpected keyword argument 'bogus'"),
                            ("idrl: {disc: {form: nope}}", "disc.form must be airl or logit"),
                            ("idrl: {disc: 5}", "disc must be a mapping of DiscriminatorConfig fields"),
                            ("bc: {nope: 1}", "bad settings for bc")]:  # fmt: skip
        algo = settings.split(":")[0]
        bad.write_text(f"tasks: [Pendulum-v1]\ndelays: [2]\nalgos: [{algo}]\n{settings}\n")
        refused(capsys, "sweep", str(bad), "--dry-run", match=match)  # before anything runs
    for limit in ("0", "soon", "-1h", "1:xx"):
        refused(
            capsys, "sweep", str(write_spec(tmp_path)), "--time-limit", limit, match="not a positive duration"
        )
    code = main(["sweep", str(write_spec(tmp_path)), "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0 and "# 4 cells (4 not started):" in out
    assert (
        "# left: 4 cells (idrl 2, bc 2); not costed, nothing filed yet: bc Pendulum-v1, idrl Pendulum-v1"
        in out
    )
    code = main(["sweep", str(write_spec(tmp_path)), "--dry-run", "--time-limit", "30m"])
    out = capsys.readouterr().out
    assert code == 0 and "# within 0.50 h on 2 workers, 2 cells would start" in out
    assert not Path(SweepSpec.load(write_spec(tmp_path)).runs).exists()  # nothing ran


def test_the_cpu_hours_left_are_costed_from_the_filed_runs(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path))
    done, going = [c for c in cells(spec) if c.algo == "idrl"]
    others = Path(spec.results) / "runs" / "idrl" / "elsewhere"
    for i, (task, wall) in enumerate([("Pendulum-v1", 3600), ("Pendulum-v1", 7200), ("Pendulum-v1", 10800),
                                      ("Hopper-v4", 99999)]):  # fmt: skip
        (others / f"n1-s{i}").mkdir(parents=True)
        (others / f"n1-s{i}" / "result.json").write_text(json.dumps({"env_id": task, "wall_s": wall}))
    _filed(spec, done).parent.mkdir(parents=True)
    _filed(spec, done).write_text("{}")
    folder = _run_dir(spec, going)  # half its budget done
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"steps": 120}))
    (folder / "metrics.jsonl").write_text(json.dumps({"step": 60}) + "\n")
    assert hours_left(spec, cells(spec)) == (1.0, ["bc Pendulum-v1"])  # median 2 h, half done


def test_a_cell_is_costed_by_the_runs_filed_on_this_cpu_once_there_are_enough(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path))
    idrl = next(c for c in cells(spec) if c.algo == "idrl")
    others = Path(spec.results) / "runs" / "idrl" / "elsewhere"

    def filed(i: int, wall: float, cpu: str) -> None:
        (others / f"n1-s{i}").mkdir(parents=True)
        result = {"env_id": "Pendulum-v1", "wall_s": wall, "hardware": {"cpu": cpu}}
        (others / f"n1-s{i}" / "result.json").write_text(json.dumps(result))

    for i in range(4):
        filed(i, 1000, "fast")
    filed(4, 1500, "slow")
    filed(5, 1600, "slow")
    assert CellCosts(spec, 0.5, cpu="slow")(idrl) == 1000  # 2 on this CPU: all 6 count
    assert CellCosts(spec, 0.5, cpu="fast")(idrl) == 1000
    filed(6, 1700, "slow")
    assert CellCosts(spec, 0.5, cpu="slow")(idrl) == 1600  # 3 on this CPU: those alone
    assert CellCosts(spec, 0.5, cpu="fast")(idrl) == 1000
    assert CellCosts(spec, 0.75, cpu="other")(idrl) == 1600  # none on it: all 7


def test_a_cell_is_costed_by_filed_runs_scaled_to_its_own_budget(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path))  # steps: 120 (bc: 120 updates)
    idrl, bc = (next(c for c in cells(spec) if c.algo == algo) for algo in ("idrl", "bc"))
    for algo, budget, wall in [("idrl", {"steps": 480}, 2000), ("bc", {"max_updates": 1200}, 600)]:
        folder = Path(spec.results) / "runs" / algo / "elsewhere" / "n1-s0"
        folder.mkdir(parents=True)
        (folder / "result.json").write_text(json.dumps({"env_id": "Pendulum-v1", "wall_s": wall}))
        (folder / "config.json").write_text(json.dumps(budget))
    assert CellCosts(spec)(idrl) == 500  # a quarter of the steps
    assert CellCosts(spec)(bc) == 60
    default = SweepSpec.load(write_spec(tmp_path, steps=None, algos=["idrl", "airl", "bc"]))
    assert CellCosts(default)(idrl) == pytest.approx(2000 * 1_000_000 / 480)  # the default: 1M steps
    assert CellCosts(default)(bc) == 600 * 50_000 / 1200
    airl = next(c for c in cells(default) if c.algo == "airl")
    assert CellCosts(default)(airl) is None  # nothing of its kind filed


def test_a_workers_first_cell_fixes_its_code_and_commit_for_the_cells_after() -> None:
    """A fresh process (as a spawned worker) that starts a cell has every trainer imported and the
    commit read: later cells cannot run newer code under the first cell's commit."""
    probe = """
import json, sys
from idrl.experiments import sweep
from idrl.provenance import git_commit
trainers = lambda: sorted(m for m in sys.modules if m.startswith("idrl.train.") and m.count(".") == 2)
before = trainers()
sweep._pin_code()
print(json.dumps([before, trainers(), git_commit.cache_info().currsize]))
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    before, after, commits = json.loads(out)
    assert "idrl.train.airl" not in before  # the sweep module alone does not load them
    assert {"idrl.train.airl", "idrl.train.bc", "idrl.train.idrl_trainer"} <= set(after) and commits == 1


def test_a_run_resumed_across_cpus_is_costed_by_its_segments_on_this_one() -> None:
    segments = [
        {"steps": [0, 100], "wall_s": 50.0, "cpu": "fast"},
        {"steps": [100, 300], "wall_s": 400.0, "cpu": "slow"},
        {"steps": [300, 400], "wall_s": 200.0, "cpu": "slow"},
    ]
    resumed = {"wall_s": 650.0, "steps": 400, "hardware": {"cpu": "slow"}, "segments": segments}
    assert wall_on(resumed, "slow") == 800.0  # 600 s for 300 steps there: 2 s a step, 400 steps
    assert wall_on(resumed, "fast") == 200.0 and wall_on(resumed, "other") is None
    unknown = {**resumed, "segments": [{"steps": [0, 300], "wall_s": 450.0}, segments[2]]}
    assert wall_on(unknown, "slow") == 650.0  # a first stretch of no known CPU: the one it finished on
    assert wall_on(unknown, "fast") is None
    before = {"wall_s": 650.0, "steps": 400, "hardware": {"cpu": "slow"}}  # filed before segments
    assert wall_on(before, "slow") == 650.0 and wall_on(before, "fast") is None


def test_under_a_time_limit_a_cell_starts_only_if_its_kind_fits_in_the_time_left(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path))
    grid = cells(spec)
    idrl = [c for c in grid if c.algo == "idrl"]
    others = Path(spec.results) / "runs" / "idrl" / "elsewhere"
    for i, wall in enumerate([3600, 7200, 10800, 14400]):
        (others / f"n1-s{i}").mkdir(parents=True)
        (others / f"n1-s{i}" / "result.json").write_text(
            json.dumps({"env_id": "Pendulum-v1", "wall_s": wall})
        )
    cost = CellCosts(spec, FIT_QUANTILE)
    assert cost(idrl[0]) == 14400 and CellCosts(spec)(idrl[0]) == 10800  # the 3rd quartile; the median
    assert next_cell(idrl, cost, None) == idrl[0]  # no limit: in grid order
    assert next_cell(idrl, cost, 14400) == idrl[0]
    assert next_cell(idrl, cost, 14399) is None
    assert next_cell(grid, cost, 60) == grid[1] and grid[1].algo == "bc"  # nothing filed to judge bc by
    assert next_cell(grid, cost, 0) is None
    folder = _run_dir(spec, idrl[1])  # half its budget done
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"steps": 120}))
    (folder / "metrics.jsonl").write_text(json.dumps({"step": 60}) + "\n")
    assert next_cell(idrl, cost, 7200) == idrl[1]
    # --dry-run --time-limit: what a sweep would start, and when (bc, not costed, holds its slot)
    assert plan(spec, 1, 21600) == [(idrl[0], 0.0), (grid[1], 14400.0)]
    assert plan(spec, 2, 21600) == [(idrl[0], 0.0), (grid[1], 0.0), (idrl[1], 14400.0)]
    with subprocess.Popen(["sleep", "60"]) as other:  # a second sweep trains the first cell: left to it
        _run_dir(spec, idrl[0]).mkdir(parents=True)
        (_run_dir(spec, idrl[0]) / OWNER).write_text(f"{socket.gethostname()} {other.pid}")
        assert plan(spec, 2, 21600) == [(grid[1], 0.0), (idrl[1], 0.0), (grid[3], 7200.0)]
        other.kill()
    assert plan(spec, 1, 21600)[0] == (idrl[0], 0.0)  # its process ended: the cell is free again


def test_a_time_limit_stops_the_cells_at_it_and_the_next_sweep_resumes_them(capsys, tmp_path: Path) -> None:
    """At the limit the cell under way finishes its episode, checkpoints and stops; the cell that did
    not fit is not started; the exit is clean, and a sweep run again resumes and files both."""
    import torch

    idrl = {**TINY["idrl"], "checkpoint_every": 10_000}  # only the stop writes a checkpoint
    path = write_spec(tmp_path, delays=[2], algos=["idrl"], seeds=[0, 1], steps=600, idrl=idrl)
    code = main(["sweep", str(path), "--workers", "1", "--quiet", "--time-limit", "1s"])
    out = capsys.readouterr().out
    spec = SweepSpec.load(path)
    first, second = cells(spec)
    assert (
        code == 0
        and "0 filed now" in out
        and "1 stopped at the time limit, 1 not started (would not fit)" in out
    )
    assert f"stopped at the time limit: {first.name} (checkpointed; the next sweep resumes it)" in out
    stopped_at = torch.load(_run_dir(spec, first) / "checkpoint.pt", weights_only=True)["step"]
    assert 0 < stopped_at < 600 and stopped_at % 200 == 0  # at an episode's end (Pendulum-v1: 200 steps)
    assert not (_run_dir(spec, first) / "result.json").exists() and not _run_dir(spec, second).exists()
    assert f"started: {first.name}\n" in out  # nothing filed yet to cost it by
    said = f"stopped at the time limit: {first.name} ("
    assert re.search(re.escape(said) + rf"\d+ min, checkpointed at {stopped_at / 6:.0f}%\)", out)
    lines: list[str] = []
    report = sweep(spec, workers=1, progress=False, log=lines.append)
    assert report.done == [first.name, second.name] and not report.stopped and not report.deferred
    assert lines[0].endswith(f"started: {first.name} (resumed at {stopped_at / 6:.0f}%)")
    assert json.loads((_run_dir(spec, first) / "result.json").read_text())["steps"] == 600


def test_a_time_limit_stops_the_cells_on_a_joined_ray_cluster(tmp_path: Path) -> None:
    """On a Ray cluster joined (not started by the sweep), cells run one per CPU of the cluster, and at
    the limit each stops at an episode's end with a checkpoint (not a crash, not retried)."""
    ray = pytest.importorskip("ray")
    import torch

    idrl = {**TINY["idrl"], "checkpoint_every": 100_000}  # only the stop writes a checkpoint
    spec = SweepSpec.load(
        write_spec(tmp_path, delays=[2], algos=["idrl"], seeds=[0, 1], steps=6000, idrl=idrl)
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        report = sweep(spec, backend="ray", progress=False, time_limit_s=5)
    finally:
        ray.shutdown()
    assert sorted(report.stopped) == sorted(c.name for c in cells(spec))  # both at once: 2 CPUs
    assert not report.done and not report.failed and not report.deferred
    for cell in cells(spec):
        step = torch.load(_run_dir(spec, cell) / "checkpoint.pt", weights_only=True)["step"]
        assert 0 < step < 6000 and step % 200 == 0


@pytest.mark.parametrize("whole_group", [True, False], ids=["ctrl-c", "kill-sweep-alone"])
def test_ctrl_c_stops_a_live_sweep_and_the_next_one_resumes(tmp_path: Path, whole_group: bool) -> None:
    """A real `idrl sweep` process, interrupted mid-episode before any checkpoint was due (Ctrl-C,
    reaching its workers too, or a `kill` of the sweep alone, which it passes on), lets its cell
    finish the episode and checkpoint there, says so, and exits 130; run again, it resumes the cell
    from that checkpoint and files it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import torch

    idrl = {**TINY["idrl"], "checkpoint_every": 10_000}  # no checkpoint due before the end
    path = write_spec(tmp_path, delays=[2], algos=["idrl"], steps=600, idrl=idrl)
    spec = SweepSpec.load(path)
    cell = cells(spec)[0]
    folder = default_run_dir(spec.runs, cell.algo, cell.dataset, cell.demos, cell.seed)
    cmd = [sys.executable, "-m", "idrl_cli.main", "sweep", str(path), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    deadline = time.time() + 120
    while not (folder / "best").exists():  # the cell is in its loop (first evaluation: step 120)
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    if whole_group:
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the whole process group
    else:
        proc.terminate()  # SIGTERM to the sweep alone, as `kill PID` does
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "run the same sweep again" in err, err
    assert not (folder / "result.json").exists()
    stopped_at = torch.load(folder / "checkpoint.pt", weights_only=True)["step"]
    assert 0 < stopped_at < 600 and stopped_at % 200 == 0  # at an episode's end (Pendulum-v1: 200 steps)
    said = rf"stopped by the interrupt: {re.escape(cell.name)} \(\d+ min, checkpointed at {stopped_at / 600:.0%}\)"
    assert re.search(said, out) and "interrupted: 1 running cell(s)" in out, out
    shown = Path(spec.results) / "progress" / folder.relative_to(spec.runs)  # its curve so far, filed
    assert json.loads((shown / "progress.json").read_text())["step"] == stopped_at
    report = sweep(spec, progress=False)
    assert report.done == [cell.name] and json.loads((folder / "result.json").read_text())["steps"] == 600
    assert not shown.exists()  # filing the finished cell removed its snapshot


def test_an_interrupted_ray_sweep_lets_its_cells_checkpoint_at_an_episode_end(tmp_path: Path) -> None:
    """On Ray a Ctrl-C of the sweep reaches its tasks through the sweep's stop flag (a cluster's
    workers get no signal): each finishes its episode and checkpoints there, then the sweep raises."""
    pytest.importorskip("ray")
    import _thread
    import threading
    import time

    import torch

    idrl = {**TINY["idrl"], "checkpoint_every": 10_000}  # no checkpoint due before the end
    spec = SweepSpec.load(write_spec(tmp_path, delays=[2], algos=["idrl"], steps=600, idrl=idrl))
    cell = cells(spec)[0]
    folder, running = _run_dir(spec, cell), threading.Event()
    running.set()

    def ctrl_c() -> None:  # once the cell is in its loop (first evaluation: step 120)
        while running.is_set() and not (folder / "best").exists():
            time.sleep(0.1)
        if running.is_set():
            _thread.interrupt_main()

    threading.Thread(target=ctrl_c, daemon=True).start()
    lines: list[str] = []
    try:
        with pytest.raises(KeyboardInterrupt):
            sweep(spec, backend="ray", workers=1, progress=False, log=lines.append)
    finally:
        running.clear()
    stopped_at = torch.load(folder / "checkpoint.pt", weights_only=True)["step"]
    assert 0 < stopped_at < 600 and stopped_at % 200 == 0 and not (folder / "result.json").exists()
    assert re.search(rf"stopped by the interrupt: {re.escape(cell.name)} .*checkpointed at", lines[-1]), lines


def test_a_worker_interrupted_alone_stops_the_sweep(tmp_path: Path) -> None:
    """A Ctrl-C or kill of one worker process (not the sweep's): its cell checkpoints at its
    episode's end, and the sweep stops rather than hand that worker, which stops each cell it is
    given, the cells left."""
    import signal
    import threading
    import time

    idrl = {**TINY["idrl"], "checkpoint_every": 10_000}
    spec = SweepSpec.load(write_spec(tmp_path, algos=["idrl"], steps=600, idrl=idrl))
    first, second = cells(spec)
    folder = _run_dir(spec, first)

    def kill_worker() -> None:  # once the cell is in its loop; its folder's owner is the worker
        deadline = time.time() + 120
        while not (folder / "best").exists() and time.time() < deadline:
            time.sleep(0.1)
        os.kill(int((folder / OWNER).read_text().split()[1]), signal.SIGINT)

    threading.Thread(target=kill_worker, daemon=True).start()
    lines: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        sweep(spec, workers=1, progress=False, log=lines.append)
    assert [line.split(" ", 1)[1].split(":")[0] for line in lines] == [
        "started",
        "stopped by the interrupt",
        "interrupted",
    ]
    assert (folder / "checkpoint.pt").exists() and not _run_dir(spec, second).exists()


def test_a_signal_reaching_an_idle_worker_is_a_stop_request_not_a_crash(tmp_path: Path) -> None:
    """Ctrl-C reaches every worker, also one between cells (its cell filed, none left for it): that
    one must not die, for its pool's death would kill the cells still running without a checkpoint."""
    import signal
    import time

    from idrl import interrupt

    pool = LocalBackend(SweepSpec.load(write_spec(tmp_path)), 1, None)
    try:
        worker = pool.pool.submit(os.getpid).result(timeout=60)
        os.kill(worker, signal.SIGINT)
        time.sleep(1)
        assert pool.pool.submit(interrupt.requested).result(timeout=60)  # alive, and asked to stop
    finally:
        pool.close()


def test_a_cell_another_process_trains_is_left_to_it(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path, algos=["bc"]))
    busy, free = cells(spec)
    folder = _run_dir(spec, busy)
    folder.mkdir(parents=True)
    with subprocess.Popen(["sleep", "60"]) as other:  # say, a second sweep over the same grid
        (folder / OWNER).write_text(f"{socket.gethostname()} {other.pid}")
        lines: list[str] = []
        report = sweep(spec, workers=1, progress=False, log=lines.append)
        with pytest.raises(FolderInUse):  # claimed after the sweep handed the cell out: the worker's check
            run_cell(spec, busy)
        other.kill()
    assert report.elsewhere == [busy.name] and report.done == [free.name] and not report.failed
    assert not (folder / "config.json").exists()  # untouched
    assert [line.split(" ", 1)[1].split(":")[0] for line in lines] == ["in use elsewhere", "started", "filed"]
    evaluation = json.loads(_filed(spec, free).read_text())
    said = f"filed: {free.name}: {evaluation['return_mean']:.2f} +- {evaluation['return_std']:.2f}"
    assert re.search(re.escape(said) + r" \(\d+ min\)$", lines[2])


def test_a_cell_left_to_another_process_and_filed_by_it_meanwhile_is_reported_so(tmp_path: Path) -> None:
    spec = SweepSpec.load(write_spec(tmp_path, algos=["bc"]))
    busy, free = cells(spec)
    folder = _run_dir(spec, busy)
    folder.mkdir(parents=True)

    def log(line: str) -> None:  # the other process files its cell while this sweep trains the other
        print(line)
        if "started: " in line:
            _filed(spec, busy).parent.mkdir(parents=True)
            _filed(spec, busy).write_text(json.dumps({"return_mean": 1.0, "return_std": 0.0}))

    with subprocess.Popen(["sleep", "60"]) as other:
        (folder / OWNER).write_text(f"{socket.gethostname()} {other.pid}")
        report = sweep(spec, workers=1, progress=False, log=log)
        other.kill()
    assert report.filed_elsewhere == [busy.name] and not report.elsewhere and report.done == [free.name]


def test_a_standard_dataset_made_for_a_sweep_says_why_it_differs_from_the_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The sweep makes it, uses it as made (its runs record its checksum), and logs the one line."""
    from idrl.data import manifest as manifest_module
    from idrl.data.loader import resolve_dataset
    from idrl.data.manifest import ManifestEntry, write_manifest
    from idrl.experiments.sweep import prepare_datasets
    from idrl.provenance import software_versions

    dataset = "idrl/pendulum-v1-d2-random-v0"
    entry = ManifestEntry(id=dataset, env_id="Pendulum-v1", delay=2, episodes=2, num_envs=2, policy="random",
                          pre_actions="random", checksum="sha256:0", software=software_versions())  # fmt: skip
    manifest = tmp_path / "manifest.json"
    write_manifest([entry], manifest)
    monkeypatch.setattr(manifest_module, "MANIFEST", manifest)
    spec = SweepSpec.load(write_spec(tmp_path, delays=[2], dataset=dataset, make="manifest"))
    lines: list[str] = []
    prepare_datasets(spec, progress=False, log=lines.append)
    resolve_dataset(dataset)  # made, and kept
    assert len(lines) == 1 and lines[0].startswith(f"made {dataset} (sha256:")
    assert "does not say which CPU it was made on" in lines[0]
    prepare_datasets(spec, progress=False, log=lines.append)  # there already: nothing made, nothing said
    assert len(lines) == 1
