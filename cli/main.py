"""`idrl`: the command line. Every command builds a config and calls the library; no logic lives here.

Bad input ends with one line on stderr (``idrl: error: ...``) and exit code 2, never a traceback.
"""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from idrl import interrupt
from idrl.errors import IdrlError

if TYPE_CHECKING:
    from idrl.experts.zoo import ZooEntry
    from idrl.hub.client import Pushed


def _command_line() -> str:
    return "idrl " + " ".join(shlex.quote(a) for a in sys.argv[1:])


results_option = click.option(
    "--results", "results_dir", type=click.Path(file_okay=False), default="results", show_default=True
)


def _widths(_ctx: click.Context, _param: click.Parameter, value: str) -> tuple[int, ...]:
    """'256,256' -> (256, 256): layer widths, each at least 1."""
    try:
        widths = tuple(int(w) for w in value.split(","))
    except ValueError:
        widths = ()
    if not widths or min(widths) < 1:
        raise click.BadParameter(f"{value!r} is not a list of layer widths such as 256,256")
    return widths


_DURATION = re.compile(r"(?:(\d+(?:\.\d*)?)h)?(?:(\d+(?:\.\d*)?)m)?(?:(\d+(?:\.\d*)?)s?)?")


def _duration(_ctx: click.Context, _param: click.Parameter, value: str | None) -> float | None:
    """'2h30m', '90m', '5400s', '5400' or a batch job's '2:30:00' -> seconds (positive)."""
    if value is None:
        return None
    parts, match = value.strip().split(":"), _DURATION.fullmatch(value.strip())
    seconds = None
    if len(parts) in (2, 3) and all(p.isdigit() for p in parts):  # [H:]MM:SS
        seconds = float(sum(int(p) * 60**k for k, p in enumerate(reversed(parts))))
    elif match and any(match.groups()):
        seconds = sum(float(g or 0) * k for g, k in zip(match.groups(), (3600, 60, 1), strict=True))
    if not seconds:
        raise click.BadParameter(f"{value!r} is not a positive duration such as 2h30m, 90m, 5400 or 2:30:00")
    return seconds


device_option = click.option(
    "--device", default="auto", show_default=True, help="auto (CUDA if available), cpu or cuda."
)
threads_option = click.option(
    "--threads", type=int, default=1, show_default=True, help="Torch threads (1 is fastest here)."
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="idrl")
def cli() -> None:
    """Imitation learning from delayed demonstrations."""


@cli.command()
@click.option("--env", "env_id", default="InvertedPendulum-v4", show_default=True, help="Gymnasium task id.")
@click.option("--delay", type=int, default=5, show_default=True, help="Constant observation delay D (steps).")
@click.option("--n", "n_episodes", type=int, default=10, show_default=True, help="Number of episodes.")
@click.option(
    "--policy",
    default="expert",
    show_default=True,
    help="'expert' (the shipped one), 'random' or a policy folder.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Episode i is reset with seed + i.")
@click.option(
    "--num-envs", type=int, default=1, show_default=True, help="Vector environments stepped together."
)
@click.option("--processes", is_flag=True, help="Step each environment in a worker process of its own.")
@click.option(
    "--pre-actions",
    type=click.Choice(["zeros", "random"]),
    default=None,
    help="Pre-episode action slots [default: the policy's, else zeros].",
)
@click.option("--dataset-id", default=None, help="Dataset id [default: idrl/<task>-d<D>-<policy>-v0].")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Minari root to write into.")
@click.option("--force", is_flag=True, help="Replace an existing dataset with the same id.")
@threads_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def collect(quiet: bool, **options: object) -> None:
    """Roll a policy out under an observation delay and write a Minari dataset."""
    from idrl.data.collect import CollectConfig
    from idrl.data.collect import collect as run

    path = run(CollectConfig(**options), progress=not quiet, command=_command_line())
    click.echo(f"wrote {path}")


@cli.command()
@click.option("--dataset", required=True, help="A dataset id or path.")
@click.option(
    "--algo",
    type=click.Choice(["idrl", "idrl-noaux", "dac", "airl", "bc", "bc-aug"]),
    default="idrl",
    show_default=True,
    help="idrl (the paper's), idrl-noaux (plain SAC on x^D), dac, airl (PPO), bc (all three on s_{t-D}), bc-aug (on x^D).",
)
@click.option(
    "--steps",
    type=int,
    default=None,
    help="Environment steps (bc: updates) [default: 100k InvertedPendulum, 1M others].",
)
@click.option(
    "--n-traj", type=int, default=None, help="Use K demonstrations, chosen reproducibly [default: all]."
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--aux-delay", type=int, default=0, show_default=True, help="tau of AD-SAC (0: the true state)."
)
@device_option
@click.option("--bf16", is_flag=True, help="bfloat16 autocast of the updates (parameters stay float32).")
@click.option("--eval-every", type=int, default=None, help="[default: 5,000; airl 50,000]")
@threads_option
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="Run folder [default: runs/<algo>/<dataset>/...].",
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its checkpoint.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def train(algo: str, out: str | None, resume: bool, quiet: bool, **options: object) -> None:
    """Recover the expert's behaviour from a delayed-demonstration dataset."""
    from idrl.train.loop import default_run_dir

    run_dir = (
        Path(out)
        if out
        else default_run_dir(
            "runs", algo, options["dataset"], options["n_traj"], options["seed"], bool(options["bf16"])
        )
    )
    if options["eval_every"] is None:
        del options["eval_every"]  # each algorithm's own default
    if algo == "airl":
        from idrl.train.airl import AIRLConfig, train_airl

        aux_delay, bf16, device = options.pop("aux_delay"), options.pop("bf16"), options.pop("device")
        if aux_delay or bf16 or device == "cuda":
            raise IdrlError(
                "--aux-delay, --bf16 and --device cuda apply to the off-policy trainers, not airl (CPU)"
            )
        result = train_airl(AIRLConfig(**options), run_dir, resume=resume, progress=not quiet)
    elif algo in ("bc", "bc-aug"):
        from idrl.train.bc import BCConfig, train_bc

        steps = options["steps"]
        config = BCConfig(
            dataset=options["dataset"], augmented=algo == "bc-aug", n_traj=options["n_traj"], seed=options["seed"],
            threads=options["threads"], **({} if steps is None else {"max_updates": steps}),
        )  # fmt: skip
        result = train_bc(config, run_dir, resume=resume, progress=not quiet)
    else:
        from idrl.train.idrl_trainer import IDRLConfig, train_idrl

        result = train_idrl(IDRLConfig(algo=algo, **options), run_dir, resume=resume, progress=not quiet)
    click.echo(f"{algo}: validation return {result['final_validation_return']:.1f} -> {run_dir}")


@cli.command("eval")
@click.option("--policy", "policy_path", required=True, help="A policy folder.")
@click.option("--episodes", type=int, default=20, show_default=True)
def eval_policy(policy_path: str, episodes: int) -> None:
    """Mean and std return of a policy over deterministic episodes in its delayed task (report seeds)."""
    from idrl.experts.zoo import evaluate_policy
    from idrl.policy import load_policy

    policy = load_policy(policy_path)
    result = evaluate_policy(policy, episodes)
    spec = policy.spec
    click.echo(
        f"{spec.name} {spec.env_id} D={spec.delay}: return {result['return_mean']:.2f} +- {result['return_std']:.2f} "
        f"over {episodes} episodes"
    )


@cli.group()
def results() -> None:
    """File finished runs as result files."""


@results.command("add")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@results_option
def results_add(run_dir: str, results_dir: str) -> None:
    """Evaluate a finished run on the report seeds and file it under RESULTS/runs/."""
    from idrl.experiments.report import archive

    click.echo(f"filed {archive(Path(run_dir), Path(results_dir))}")


@results.command("snapshot")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@results_option
def results_snapshot(run_dir: str, results_dir: str) -> None:
    """File the curve so far of a run still under way under RESULTS/progress/ (validation seeds)."""
    from idrl.experiments.report import snapshot

    click.echo(f"filed {snapshot(Path(run_dir), Path(results_dir))}")


@results.command("reference")
@click.option("--env", "env_id", default="InvertedPendulum-v4", show_default=True)
@click.option("--delay", type=int, required=True)
@results_option
def results_reference(env_id: str, delay: int, results_dir: str) -> None:
    """Uniform-random and zero-action returns of a delayed task, as a result file."""
    from idrl.delay import check_delay
    from idrl.envs import check_env_id
    from idrl.experiments.report import reference_rows

    check_env_id(env_id)
    check_delay(delay)
    click.echo(f"wrote {reference_rows(env_id, delay, Path(results_dir))}")


@cli.command()
@click.argument("results_dir", type=click.Path(exists=True, file_okay=False), default="results")
@click.option("--out", type=click.Path(dir_okay=False), default="docs/results.md", show_default=True)
@click.option("--figures", type=click.Path(file_okay=False), default="docs/figures", show_default=True)
@click.option("--latex", type=click.Path(dir_okay=False), default="docs/results.tex", show_default=True)
def report(results_dir: str, out: str, figures: str, latex: str) -> None:
    """Write the results tables, learning curves and LaTeX tables from the result files alone."""
    from idrl.experiments.report import write_report

    n = write_report(Path(results_dir), Path(out), Path(figures), Path(latex))
    click.echo(f"wrote {out}, {latex} and {n} figures in {figures}")


@cli.group()
def expert() -> None:
    """Train delayed experts: the delay-free SAC teacher, then VDPO per delay."""


@expert.command("teacher")
@click.option("--env", "env_id", default="InvertedPendulum-v4", show_default=True, help="Gymnasium task id.")
@click.option("--steps", type=int, default=None, help="Environment steps [default: the task's budget].")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--eval-every", type=int, default=10_000, show_default=True)
@click.option("--checkpoint-every", type=int, default=20_000, show_default=True)
@click.option(
    "--state-noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
    help="Noise on the actor's input, in state stds (the critics see the true state): a teacher robust to a belief's error.",
)  # fmt: skip
@threads_option
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="Run folder [default: runs/experts/<task>/teacher-s<seed>, teacher-noise<x>-s<seed> with --state-noise].",
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its checkpoint.")
@click.option(
    "--ship", is_flag=True,
    help="Once finished, ship the teacher (unless the shipped one's validation return is as high) and file the run.",
)  # fmt: skip
@click.option("--quiet", is_flag=True, help="No progress bar.")
def expert_teacher(
    env_id: str, out: str | None, resume: bool, ship: bool, quiet: bool, **options: object
) -> None:
    """Train the delay-free SAC teacher of a task (shared by all its delays)."""
    from idrl.envs import check_env_id
    from idrl.experts.teacher import TeacherConfig, train_teacher

    check_env_id(env_id)
    config = TeacherConfig(env_id=env_id, **options)
    run_dir = Path(out) if out else Path("runs/experts") / env_id.lower() / config.run_name
    result = train_teacher(config, run_dir, resume=resume, progress=not quiet)
    click.echo(f"teacher {env_id}: validation return {result['final_validation_return']:.1f} -> {run_dir}")
    if ship:
        _ship_finished(run_dir)


@expert.command("train")
@click.option("--env", "env_id", default="InvertedPendulum-v4", show_default=True, help="Gymnasium task id.")
@click.option("--delay", type=int, required=True, help="Constant observation delay D (steps).")
@click.option("--steps", type=int, default=200_000, show_default=True, help="VDPO environment steps.")
@click.option(
    "--belief", type=click.Choice(["head", "rollout", "direct", "transformer"]), default="head", show_default=True,
    help="The belief of the current state: an MLP head on the policy, a one-step model rolled out, "
    "one network predicting the window at once, or the reference's causal transformer (for a GPU).",
)  # fmt: skip
@click.option(
    "--belief-hidden", default="256,256", show_default=True, metavar="W,W,...", callback=_widths,
    help="The belief model's layer widths (transformer: one width per block; the reference's: 256,256,256).",
)  # fmt: skip
@click.option(
    "--belief-horizon", type=int, default=1, show_default=True,
    help="Rollout belief: the steps of its rollout its loss trains on (1 to the delay).",
)  # fmt: skip
@click.option(
    "--teacher-steps", type=int, default=None,
    help="Teacher steps, when one is trained [default: the task's budget; a shipped teacher is used if there is one].",
)  # fmt: skip
@click.option(
    "--teacher-noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
    help="Distil from a teacher trained with this --state-noise (a shipped one with it, else trained here).",
)  # fmt: skip
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--eval-every", type=int, default=10_000, show_default=True)
@click.option(
    "--stop-at", default=None, metavar="RETURN|paper",
    help="Finish at the first validation return this high ('paper': the paper's expert for the task and delay).",
)  # fmt: skip
@threads_option
@device_option
@click.option("--root", type=click.Path(file_okay=False), default="runs/experts", show_default=True)
@click.option("--resume", is_flag=True, help="Continue stopped runs from their checkpoints.")
@click.option(
    "--ship", is_flag=True,
    help="Once finished (and at --stop-at, if given), ship the expert and its teacher (unless shipped "
    "ones have validation returns as high) and file both runs.",
)  # fmt: skip
@click.option("--quiet", is_flag=True, help="No progress bar.")
def expert_train(
    env_id: str, delay: int, steps: int, belief: str, belief_hidden: tuple[int, ...], belief_horizon: int,
    teacher_steps: int | None,
    teacher_noise: float, seed: int, eval_every: int, stop_at: str | None, threads: int, device: str, root: str,
    resume: bool, ship: bool, quiet: bool,
) -> None:  # fmt: skip
    """Train the task's teacher (once, shared by all delays) and the VDPO expert for DELAY."""
    from idrl.delay import check_delay
    from idrl.envs import check_env_id
    from idrl.experts.paper import stop_at_target
    from idrl.experts.teacher import TeacherConfig
    from idrl.experts.vdpo import VDPOConfig, train_expert

    check_env_id(env_id)
    check_delay(delay)
    teacher = TeacherConfig(env_id=env_id, steps=teacher_steps, seed=seed, eval_every=eval_every,
                            threads=threads, state_noise=teacher_noise)  # fmt: skip
    config = VDPOConfig(env_id=env_id, delay=delay, teacher="", steps=steps, seed=seed, eval_every=eval_every,
                        threads=threads, belief=belief, belief_horizon=belief_horizon,
                        belief_hidden=belief_hidden, device=device,
                        stop_at=stop_at_target(stop_at, env_id, delay))  # fmt: skip
    run_dir, result = train_expert(teacher, config, Path(root), resume=resume, progress=not quiet)
    reached = f" (reached --stop-at {result['stop_at']:.2f})" if result.get("reached_stop_at") else ""
    click.echo(
        f"vdpo {env_id} D={delay}: validation return {result['final_validation_return']:.1f} at step "
        f"{result['steps']}{reached} -> {run_dir}"
    )
    if ship:
        _ship_finished(run_dir)


expert.add_command(eval_policy, "eval")


@expert.command("ship")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--teacher", "teacher_dir", required=True, type=click.Path(exists=True, file_okay=False))
def expert_ship(run_dir: str, teacher_dir: str) -> None:
    """Evaluate a finished VDPO run on the report seeds and add it, with its card, to the zoo."""
    from idrl.experts.zoo import ship, teacher_shelf

    entry = ship(Path(run_dir), Path(teacher_dir))
    _echo_shipped(entry)
    if not (teacher_shelf(entry.card["teacher"]["config"]) / "card.json").exists():
        click.echo(f"its teacher is not shipped yet: `idrl expert ship-teacher {teacher_dir}` keeps it")


def _echo_shipped(entry: ZooEntry) -> None:
    """Say what was shipped; a new expert's (task, delay) gets its standard dataset's manifest entry."""
    from idrl.data.manifest import add_standard

    ev = entry.card["evaluation"]
    what = f"the {entry.env_id} teacher" if entry.is_teacher else f"{entry.env_id} D={entry.delay}"
    click.echo(f"shipped {what}: {ev['return_mean']:.2f} +- {ev['return_std']:.2f} -> {entry.path}")
    if entry.is_teacher:
        return
    standard, added = add_standard(entry.env_id, entry.delay)
    if added:
        click.echo(
            f"added {standard.id} to the manifest; make it and record its checksum with "
            f"`idrl datasets make {standard.id} --record`"
        )


@expert.command("ship-teacher")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
def expert_ship_teacher(run_dir: str) -> None:
    """Evaluate a finished teacher run on the report seeds and ship it, so that no later machine
    trains the task's teacher again (`idrl expert train` restores it)."""
    from idrl.experts.zoo import ship_teacher

    _echo_shipped(ship_teacher(Path(run_dir)))


def _ship_finished(run_dir: Path) -> None:
    """--ship: ship the run unless it falls short (see `ship_finished`), and file it either way."""
    from idrl.experts.zoo import ship_finished

    for done in ship_finished(run_dir):
        if done.entry is None:
            click.echo(f"{done.run_dir} not shipped: {done.why_not}")
        else:
            _echo_shipped(done.entry)
        click.echo(f"filed {done.run_dir} -> {done.filed}")


_filed_option = click.option(
    "--filed", type=click.Path(file_okay=False), default="results/experts", show_default=True,
    help="Where finished expert runs are filed (in the repository).",
)  # fmt: skip


@expert.command("file")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@_filed_option
def expert_file(run_dir: str, filed: str) -> None:
    """Keep a finished teacher or VDPO run's config, result and curve in the repository (FILED), so
    that docs/experts.md can list it after the machine that trained it is gone."""
    from idrl.experts.zoo import file_run

    click.echo(f"filed {run_dir} -> {file_run(Path(run_dir), Path(filed))}")


@expert.command("report")
@click.option("--out", type=click.Path(dir_okay=False), default="docs/experts.md", show_default=True)
@click.option(
    "--runs", type=click.Path(file_okay=False), default="runs/experts", show_default=True,
    help="Where to look for runs under way.",
)  # fmt: skip
@_filed_option
def expert_report(out: str, runs: str, filed: str) -> None:
    """Write the table of shipped experts beside the paper's (from the cards), the shipped teachers,
    the filed VDPO runs that were not shipped, and the runs under way."""
    from idrl.experts.zoo import report
    from idrl.fileutil import write_text_atomic

    write_text_atomic(Path(out), report(runs=Path(runs), filed=Path(filed)))
    click.echo(f"wrote {out}")


@expert.command("list")
def expert_list() -> None:
    """The shipped experts, then the shipped teachers."""
    from idrl.experts.zoo import list_experts, list_teachers

    for e in [*list_experts(), *list_teachers()]:
        ev = e.card["evaluation"]
        click.echo(
            f"{e.env_id:22s} D={e.delay:<3d} return {ev['return_mean']:9.2f} +- {ev['return_std']:7.2f}  {e.path}"
        )


@cli.group()
def datasets() -> None:
    """List, show and check local datasets."""


_root_option = click.option(
    "--root",
    type=click.Path(file_okay=False),
    default=None,
    help="Minari root [default: MINARI_DATASETS_PATH].",
)


@datasets.command("list")
@_root_option
@click.option("--standard", is_flag=True, help="The manifest's standard datasets, made here or not.")
def datasets_list(root: str | None, standard: bool) -> None:
    """The idrl datasets under the Minari root."""
    from idrl.data.catalog import list_datasets

    if standard:
        from idrl.data.manifest import standard_status

        click.echo(f"{'id':50s} {'env':22s} {'D':>3s} {'episodes':>8s} {'checksum':>9s} {'here':>5s}")
        for entry, here in standard_status(root):
            recorded = "recorded" if entry.checksum else "-"
            click.echo(
                f"{entry.id:50s} {entry.env_id:22s} {entry.delay:3d} {entry.episodes:8d} {recorded:>9s} "
                f"{'yes' if here else 'no':>5s}"
            )
        click.echo("make one with `idrl datasets make ID`")
        return
    rows = list_datasets(root)
    if not rows:
        click.echo("no idrl datasets; make one with `idrl collect`")
        return
    click.echo(
        f"{'id':50s} {'env':22s} {'D':>3s} {'policy':10s} {'episodes':>8s} {'steps':>9s} {'return':>18s}"
    )
    for r in rows:
        ret = f"{r.meta.return_mean:.1f} +- {r.meta.return_std:.1f}"
        click.echo(
            f"{r.dataset_id:50s} {r.meta.env_id:22s} {r.meta.delay:3d} {r.meta.policy.name:10s} "
            f"{r.meta.num_episodes:8d} {r.meta.num_steps:9d} {ret:>18s}"
        )


@datasets.command("show")
@click.argument("dataset")
@_root_option
def datasets_show(dataset: str, root: str | None) -> None:
    """The metadata of DATASET (an id or a path)."""
    from idrl.data.catalog import describe

    click.echo(describe(dataset, root))


@datasets.command("check")
@click.argument("dataset")
@_root_option
def datasets_check(dataset: str, root: str | None) -> None:
    """Validate DATASET (an id or a path) against the idrl format and summarise it."""
    from idrl.data.catalog import check

    click.echo(check(dataset, root))


@cli.command("sweep")
@click.argument("spec", type=click.Path(exists=True, dir_okay=False))
@click.option("--backend", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option(
    "--workers", type=int, default=2, show_default=True, help="Cells at once (local, or a Ray started here)."
)
@click.option("--address", default=None, help="Ray: join this cluster instead of starting one.")
@click.option("--retries", type=int, default=1, show_default=True, help="Reruns of a crashed cell.")
@click.option(
    "--time-limit",
    callback=_duration,
    help="Start only cells that fit in it; stop the rest at it, checkpointed (2h30m, 90m, 2:30:00). "
    "With --dry-run: the cells that would start.",
)
@click.option("--dry-run", is_flag=True, help="Show the spec and its cells, run nothing.")
@click.option("--quiet", is_flag=True, help="No progress bar (each cell's start and end are still a line).")
def sweep_cmd(
    spec: str,
    backend: str,
    workers: int,
    address: str | None,
    retries: int,
    time_limit: float | None,
    dry_run: bool,
    quiet: bool,
) -> None:
    """Run a grid of training runs from a YAML SPEC; finished cells are skipped, stopped ones resume."""
    from idrl.experiments.sweep import SweepSpec, describe, sweep

    grid = SweepSpec.load(spec)
    if dry_run:
        click.echo(describe(grid, workers, time_limit))
        return
    try:
        report = sweep(grid, backend=backend, workers=workers, retries=retries, address=address,
                       progress=not quiet, time_limit_s=time_limit, log=click.echo)  # fmt: skip
    except KeyboardInterrupt:
        click.echo("idrl: interrupted; run the same sweep again to resume its stopped cells", err=True)
        raise click.exceptions.Exit(130) from None
    click.echo(
        f"sweep: {len(report.done)} filed now, {len(report.skipped)} filed before, {len(report.failed)} failed"
        + (f", {len(report.filed_elsewhere)} filed by other processes" if report.filed_elsewhere else "")
        + (f", {len(report.elsewhere)} left to the processes training them" if report.elsewhere else "")
        + (f", {len(report.stopped)} stopped at the time limit" if report.stopped else "")
        + (f", {len(report.deferred)} not started (would not fit)" if report.deferred else "")
    )
    for name in report.elsewhere:
        click.echo(f"in use elsewhere: {name} (run the sweep again once it has ended, to file it)")
    for name in report.stopped:
        click.echo(f"stopped at the time limit: {name} (checkpointed; the next sweep resumes it)")
    for name, error in report.failed.items():
        click.echo(f"failed: {name}: {error}", err=True)
    if report.failed:
        raise IdrlError(
            f"{len(report.failed)} cells failed (listed above); fix and run the sweep again to retry them"
        )


@cli.group()
def hub() -> None:
    """Share datasets and experts on the Hugging Face Hub (token: HF_TOKEN or `hf auth login`)."""


_revision_option = click.option("--revision", default=None, help="Branch, tag or commit [default: main].")


def _report_push(done: Pushed) -> None:
    state = "already there, unchanged" if done.commit is None else f"commit {done.commit}"
    click.echo(f"pushed {done.what} -> {done.url} ({state})")


@hub.command("push")
@click.argument("dataset")
@click.option("--repo-id", required=True, help="ORG/NAME; NAME is the dataset's namespace (Minari's layout).")
@click.option("--private", is_flag=True, help="Create the repository private.")
@_revision_option
@click.option("--license", "license_id", default="cc-by-4.0", show_default=True, help="For the card.")
@_root_option
def hub_push(
    dataset: str, repo_id: str, private: bool, revision: str | None, license_id: str, root: str | None
) -> None:
    """Upload DATASET (an id or a path) with a dataset card, in one commit."""
    from idrl.hub.datasets import push_dataset

    done = push_dataset(
        dataset, repo_id, private=private, revision=revision, license_id=license_id, root=root
    )
    _report_push(done)


@hub.command("pull")
@click.argument("ref")
@_revision_option
@_root_option
def hub_pull(ref: str, revision: str | None, root: str | None) -> None:
    """Download ORG/NAME (all its datasets) or ORG/NAME/<name-vN> into the local root, verified."""
    from idrl.hub.datasets import pull_dataset

    for done in pull_dataset(ref, revision=revision, root=root):
        click.echo(f"{'pulled' if done.fresh else 'already here'}: {done.dataset_id} -> {done.path}")


@hub.command("push-expert")
@click.argument("expert")
@click.option("--repo-id", required=True, help="ORG/NAME of the model repository.")
@click.option("--private", is_flag=True, help="Create the repository private.")
@_revision_option
@click.option("--license", "license_id", default="mit", show_default=True, help="For the card.")
def hub_push_expert(expert: str, repo_id: str, private: bool, revision: str | None, license_id: str) -> None:
    """Upload EXPERT (a shipped expert such as invertedpendulum-v4-d5, or its folder) with a model card."""
    from idrl.hub.experts import push_expert

    done = push_expert(expert, repo_id, private=private, revision=revision, license_id=license_id)
    _report_push(done)


@hub.command("pull-expert")
@click.argument("ref")
@_revision_option
@click.option(
    "--out", type=click.Path(file_okay=False), default=None, help="[default: ~/.idrl/experts/ORG/NAME]"
)
def hub_pull_expert(ref: str, revision: str | None, out: str | None) -> None:
    """Download an expert repository as a policy folder, verified (use it with --policy)."""
    from idrl.hub.experts import pull_expert

    folder, fresh = pull_expert(ref, revision=revision, out=out)
    click.echo(f"{'pulled' if fresh else 'already here'}: {ref} -> {folder}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the command, turning bad input into one line and exit code 2."""
    interrupt.install()
    try:
        code = cli.main(args=argv, prog_name="idrl", standalone_mode=False)  # an Exit's code, or None
    except IdrlError as err:
        click.echo(f"idrl: error: {err}", err=True)
        return 2
    except click.ClickException as err:
        click.echo(f"idrl: error: {err.format_message()} (see idrl --help)", err=True)
        return 2
    except (KeyboardInterrupt, click.Abort):
        click.echo(
            "idrl: interrupted; nothing half-written was left (a training run resumes from its last checkpoint with --resume)",
            err=True,
        )
        return 130
    return code if isinstance(code, int) else 0


@datasets.command("make")
@click.argument("dataset_id")
@_root_option
@click.option("--force", is_flag=True, help="Replace an existing dataset with the same id.")
@click.option(
    "--record",
    is_flag=True,
    help="Store its checksum, software versions and CPU in the manifest (on its software but another CPU: "
    "as that CPU's checksum).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def datasets_make(dataset_id: str, root: str | None, force: bool, record: bool, quiet: bool) -> None:
    """Regenerate a standard dataset from the shipped expert and compare it with the manifest."""
    from idrl.data.manifest import another_cpu, cpu_name, find_entry, make, recorded_hardware, why_it_differs

    entry = find_entry(dataset_id)  # as it was made: --record rewrites its versions
    path, checksum, matches = make(dataset_id, root, force, record, progress=not quiet)
    verdict = {
        None: "no checksum in the manifest yet",
        True: f"bit-identical to {entry.recorded_as(checksum)}",
        False: "DIFFERS from the manifest",
    }
    click.echo(f"wrote {path}\n{checksum}: {verdict[matches]}")
    if matches is False and record and another_cpu(entry):
        click.echo(f"recorded in the manifest as its checksum on {cpu_name(recorded_hardware())}")
    elif matches is False:
        raise IdrlError(why_it_differs(entry))


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    run()
