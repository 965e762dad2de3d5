"""``delibctl reproduce`` and ``delibctl report``: the paper's study, end to end."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.checks import (
    check_counts,
    check_executor,
    check_name,
    check_seed,
    check_workers,
    executor_option,
    given,
    refuse_changed,
    scheduler_option,
)
from delibctl.cli.config_access import config_difference, load_config
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.heavy_imports import settle_imports
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


def reproduce(
    ctx: typer.Context,
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: the paper's settings; `delibctl config show` prints them)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Study seed (overrides the config's experiment.seed)."),
    quick: bool = typer.Option(False, "--quick", help="A handful of trials (12 per process, 2 runs x 5 trials) to try it out."),
    name: Optional[str] = typer.Option(None, "--name", help="Study name (default: paper-s<seed>, or quick-s<seed> with --quick)."),
    resume: bool = typer.Option(False, "--resume", help="Finish a study (or group of replicates) of that name that was interrupted."),
    replicates: Optional[int] = typer.Option(None, "--replicates", help="Independent studies NAME-r1..rK, each with its own seeds derived from --seed, tested pooled (overrides experiment.replicates; 1: one study)."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Override learning.alpha."),
    tolerance: Optional[float] = typer.Option(None, "--tolerance", help="Override learning.tolerance (m)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Override experiment.runs."),
    trials: Optional[int] = typer.Option(None, "--trials", help="Override experiment.trials (per run)."),
    train_trials: Optional[int] = typer.Option(None, "--train-trials", help="Override experiment.train_trials (per process)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    executor: str = executor_option(),
    scheduler: Optional[str] = scheduler_option(),
    report_dir: Optional[Path] = typer.Option(None, "--report", help="Also write the report folder here."),
    as_json: bool = typer.Option(False, "--json", help="Print the study's summary as JSON."),
) -> None:
    """Re-run the paper's two experiments and print its figures with this project's numbers.

    Experiment 1 trains each predictor in turn (180 trials, a profile snapshot after 1, 3 and
    10 trials, then every 30); experiment 2 runs every selector for 20 runs x 100 trials on the
    same scenes. Everything is recorded in the store under the study's name; `delibctl report`
    draws the figures. With --replicates K, K such studies are run from seeds derived from the
    study seed and the claims are tested on all their paired runs.
    """
    check_seed(seed)
    check_counts(("--runs", runs), ("--trials", trials), ("--train-trials", train_trials))
    check_counts(("--replicates", replicates), high=1000)
    check_name("--name", name)
    check_workers(workers)
    scheduler = check_executor(ctx, executor, scheduler)
    with user_errors() as on_interrupt:
        from delibctl.experiments import study as st

        cfg = _asked_config(config, quick, seed=seed, replicates=replicates, alpha=alpha, tolerance=tolerance,
                            runs=runs, trials=trials, train_trials=train_trials)
        study = name or f"{'quick' if quick else 'paper'}-s{cfg.experiment.seed}"
        store = open_store(ctx, write=not resume)  # resuming needs a store: never create one
        group = _stored_group(store, study, resume)
        if resume:  # the stored plan decides; an option that contradicts it is a mistake
            stored = st.stored_config(store, study) or cfg
            _same_as_stored(ctx, study, stored, cfg)
            cfg = stored
        on_interrupt.say = _interrupted_study(ctx, store, study, cfg, report_dir)
        summary = _run_study(store, study, cfg, group, resume, (workers, executor, scheduler), as_json)
        if report_dir is not None:
            from delibctl.report.build import build_report

            build_report(store, study, report_dir, workers, executor, scheduler)
    _say_recorded(summary, study, as_json)


def _say_recorded(summary: dict[str, Any], study: str, as_json: bool) -> None:
    """The recorded study's summary: as JSON, or its tables, a warning if its seed is a tuning
    seed, and the command that draws its figures."""
    if as_json:
        from delibctl.kinds.reproduce import JSON_KEYS

        print_json({k: summary[k] for k in JSON_KEYS + ("physics_steps", "elapsed_s") if k in summary})
        return
    print_summary(summary)
    if summary.get("tuning_seeds_used"):
        typer.echo(f"warning: seed {', '.join(map(str, summary['tuning_seeds_used']))} is a tuning seed (tuning.seeds): "
                   "these claims are not tested on held-out seeds", err=True)
    typer.echo(f"study {study!r} recorded; `delibctl report --study {study}` writes the figures")


def _asked_config(config: Optional[Path], quick: bool, *, seed: Optional[int], replicates: Optional[int],
                  alpha: Optional[float], tolerance: Optional[float], runs: Optional[int], trials: Optional[int],
                  train_trials: Optional[int]) -> Any:
    """The config the options ask for: the file (or the paper's), --quick, then each override."""
    from delibctl.experiments import study as st

    cfg = load_config(config, experiment={"seed": seed, "replicates": replicates},
                      learning={"alpha": alpha, "tolerance": tolerance})
    if quick:
        cfg = st.quick(cfg)
    given = (("runs", runs), ("trials", trials), ("train_trials", train_trials))
    overrides: dict[str, Any] = {k: v for k, v in given if v is not None}
    if train_trials is not None:  # a shorter training keeps the early checkpoints it reaches
        overrides["early_checkpoints"] = [k for k in cfg.experiment.early_checkpoints if k < train_trials]
    if overrides:
        cfg = cfg.replace("experiment", **overrides)
    return cfg


def _stored_group(store: ExperienceStore, study: str, resume: bool) -> Any:
    """The group of replicates named ``study`` (None: none), once the name is free for a new
    study or, with --resume, names a study to finish."""
    from delibctl.experiments import study as st

    group = st.find_group(store, study)
    row = store.find_study(study)
    single = row is not None and row.kind == "study"
    if (group is not None or single) and not resume:
        raise ValueError(f"study {study!r} exists: pass --resume to finish it, or --name for a new study")
    if row is not None and group is None and not single:
        raise ValueError(f"{study!r} is the name of a {row.kind} already: choose another --name")
    if resume and group is None and not single:
        raise st.no_study(store, study, " to resume")
    return group


def _run_study(store: ExperienceStore, study: str, cfg: Any, group: Any, resume: bool,
               where: tuple[Optional[int], str, Optional[str]], as_json: bool) -> dict[str, Any]:
    """Run (or finish) the study on the executor ``where`` says; its summary, with the physics
    steps and the seconds it took."""
    from delibctl.experiments import study as st
    from delibctl.experiments.executor import make_executor
    from delibctl.experiments.summary import study_summary

    pool = make_executor(*where)
    started = time.perf_counter()
    with pool:
        steps = st.run_study(store, study, cfg, pool, group, resume=resume,
                             progress=lambda total, saved: Progress(total, study, quiet=as_json, done=saved))
    summary = study_summary(store, study)
    summary["physics_steps"] = steps
    summary["elapsed_s"] = round(time.perf_counter() - started, 2)
    return summary


# reproduce's options and the settings they set (section, key).
_SETTINGS = {"alpha": ("learning", "alpha"), "tolerance": ("learning", "tolerance"), "runs": ("experiment", "runs"),
             "trials": ("experiment", "trials"), "train_trials": ("experiment", "train_trials"),
             "replicates": ("experiment", "replicates")}


def _same_as_stored(ctx: typer.Context, study: str, stored: Any, asked: Any) -> None:
    """``reproduce --resume``: the options and config given must be what the study was started
    with (the stored plan is what is finished); a difference is refused, naming it."""
    was, now = stored.to_dict(), asked.to_dict()
    refuse_changed(ctx, f"study {study!r}", {p: was[s][k] for p, (s, k) in _SETTINGS.items()},
                   {p: now[s][k] for p, (s, k) in _SETTINGS.items()})
    if given(ctx, "config") or given(ctx, "quick"):
        from delibctl.config import from_mapping

        # The seed names the study and the replicates were compared above: the rest must match.
        now["experiment"].update(seed=was["experiment"]["seed"], replicates=was["experiment"]["replicates"])
        difference = config_difference(stored, from_mapping(now))
        if difference is not None:
            option = "--config" if given(ctx, "config") else "--quick"
            fail(f"{option}: study {study!r} was started with another config ({difference}; stored vs given)")


def _interrupted_study(ctx: typer.Context, store: ExperienceStore, study: str, cfg: Any, report_dir: Path | None) -> Callable[[], str]:
    """The line of a ``reproduce`` a signal stopped: what is saved, how to resume."""

    def line() -> str:
        from delibctl.experiments import study as st

        if not st.is_recorded(store, study):
            return f"interrupted: nothing was saved (study {study!r} had not started); run the command again"
        saved, planned = st.trials_saved(store, study, cfg)
        report = ("--report", str(report_dir)) if report_dir is not None else ()
        return (f"interrupted: {saved} of {planned} trials of study {study!r} are saved; "
                f"resume with: {command_line(ctx, 'reproduce', '--name', study, '--resume', *report)}")

    return line


def print_summary(summary: dict[str, Any]) -> None:
    from delibctl.cli.tables import show_table
    from delibctl.kinds.reproduce import study_tables

    for table in study_tables(summary):
        show_table(*table)


def report(
    ctx: typer.Context,
    study: Optional[list[str]] = typer.Option(
        None, "--study", metavar="NAME",
        help="What to report: a reproduce study or group, a sweep, a sensitivity study, or a train or evaluate batch (default: the most recent). "
             "Given twice or more: a comparison of them side by side."),
    out: Path = typer.Option(Path("report"), "--out", "-o", help="Folder to write (created if needed)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON instead of tables."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Processes drawing a study's figures (default: the number of cores)."),
    executor: str = executor_option("a study's figures are drawn", "The figures are"),
    scheduler: Optional[str] = scheduler_option(),
) -> None:
    """Write figures (PNG), report.md and report.html of anything stored, or a comparison.

    A study gets the paper's Figures 10-12 and its claims; an evaluate batch its selector's
    measures over its runs; a train batch its training table and learning curve; several
    subjects their tables side by side with tests between them, paired where they played the
    same scenes, and the figures overlaid.
    """
    if out.exists() and not out.is_dir():
        fail(f"--out: {out} exists and is not a directory")
    names = list(study or [])
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        fail(f"--study: {repeated[0]!r} given more than once")
    check_workers(workers)
    scheduler = check_executor(ctx, executor, scheduler)
    with user_errors() as on_interrupt:
        from delibctl.experiments import subjects as sj
        from delibctl.report.build import FIGURE_MODULES

        settle_imports(*FIGURE_MODULES)
        with open_store(ctx, write=False) as store:
            if names:
                chosen = [sj.resolve(store, n) for n in names]
            else:
                newest = sj.latest(store)
                if newest is None:
                    raise ValueError("nothing to report in this store: run `delibctl train`, `delibctl evaluate` "
                                     "or `delibctl reproduce` first")
                chosen = [newest]
            again = command_line(ctx, "report", *(a for c in chosen for a in ("--study", c.name)), "--out", str(out))
            on_interrupt.say = lambda: f"interrupted: the report in {out} is not finished; write it with: {again}"
            try:
                out.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ValueError(f"--out: cannot create {out} ({exc.strerror})") from None
            from delibctl.report.files import folder_note, written_before

            before = written_before(out)
            summary = _write_report(store, chosen, out, (workers, executor, scheduler))
            note = folder_note(out, before)
    _print_report(summary, as_json)
    if not as_json:
        typer.echo(f"report written to {out}/report.md and {out}/report.html" + (f"; {note}" if note else ""))


def _write_report(store: ExperienceStore, chosen: list[Any], out: Path,
                  where: tuple[Optional[int], str, Optional[str]]) -> dict[str, Any]:
    """``where``: the figures' executor (workers, executor, scheduler), for a study's report."""
    from delibctl.kinds.base import Where, write_report

    return write_report(store, chosen, out, Where(*where))


def _print_report(summary: dict[str, Any], as_json: bool) -> None:
    from delibctl.cli.tables import show_table
    from delibctl.kinds.base import kind_of
    from delibctl.report import subjects as rs

    if summary["kind"] != "comparison":
        kind = kind_of(summary["kind"])
        if as_json:
            print_json(kind.json_view(summary))
        else:
            for table in kind.tables(summary):
                show_table(*table)
        return
    if as_json:
        print_json({k: v for k, v in summary.items() if k != "parts"})
        return
    show_table("side by side", rs.COMPARISON_COLUMNS, rs.comparison_rows(summary),
               rs.comparison_caption(summary))
    show_table("tests (two-sided, 5%)", rs.TEST_COLUMNS, rs.tests_rows(summary))


def register(app: typer.Typer) -> None:
    app.command()(reproduce)
    app.command()(report)
