"""``delibctl seeds``: a stored study's config re-run at a list of seeds (experiments/seeds.py)."""

from __future__ import annotations

from typing import Any, Optional

import typer

from delibctl.cli.checks import (
    check_executor,
    check_name,
    check_resumable,
    check_workers,
    executor_option,
    scheduler_option,
)
from delibctl.cli.errors import user_errors
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store


def seeds(
    ctx: typer.Context,
    name: str = typer.Argument(..., help="The seeds study's name; seed S is stored as the study NAME-sS."),
    study: Optional[str] = typer.Option(None, "--study", help="The study or group whose config is re-run."),
    seed_list: Optional[str] = typer.Option(None, "--seeds", metavar="S1,S2,...",
                                            help="The seeds: a list (7,8,9), a range (7-11) or both."),
    resume: bool = typer.Option(False, "--resume", help="Finish the seeds study of that name (what it was started with)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    executor: str = executor_option(),
    scheduler: Optional[str] = scheduler_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Re-run a stored study's config as a study of its own at each seed; `report --study NAME` reports them.

    Tests whether the study's results hold at other seeds (held-out ones: not tuning.seeds):
    per seed the coordinator, random and that seed's best fixed arm; across the seeds, the
    coordinator against each, one-sided and paired over seeds.
    """
    check_name("NAME", name)
    check_workers(workers)
    scheduler = check_executor(ctx, executor, scheduler)
    with user_errors() as on_interrupt:
        from delibctl.experiments import seeds as sd
        from delibctl.experiments.executor import make_executor

        asked = sd.parse_seeds(seed_list) if seed_list is not None else None
        store = open_store(ctx, write=not resume)
        plan = _plan(store, name, study, asked, resume)
        on_interrupt.say = _interrupted(ctx, store, plan)
        saved, planned = sd.trials_saved(store, plan)
        with make_executor(workers, executor, scheduler) as pool, \
                Progress(max(planned, 1), name, quiet=as_json, done=saved) as bar:
            sd.run_seeds(store, plan, pool, bar)
        summary = sd.seeds_summary(store, plan)
    if as_json:
        print_json(summary)
        return
    from delibctl.cli.tables import show_table
    from delibctl.kinds.seeds import SeedsKind

    for table in SeedsKind().tables(summary):
        show_table(*table)
    used = sorted(set(plan.seeds) & set(plan.cfg.tuning.seeds))
    if used:
        typer.echo(f"warning: seed {', '.join(map(str, used))} is a tuning seed (tuning.seeds): "
                   "these claims are not tested on held-out seeds", err=True)
    typer.echo(f"seeds study {name!r} recorded; `delibctl report --study {name}` writes its report")


def _plan(store: Any, name: str, study: Optional[str], asked: Optional[tuple[int, ...]], resume: bool) -> Any:
    """The seeds study to run: the stored one to finish (what is given must match it), or a new
    one of ``study`` at the seeds ``asked``; a one-line error for anything else."""
    from delibctl.experiments import seeds as sd
    from delibctl.experiments import study as st

    stored = sd.find_seeds(store, name)
    check_resumable(store, name, "seeds study", stored, resume)
    if stored is not None:
        if study is not None and study != stored.study:
            raise ValueError(f"--study: seeds study {name!r} was started with --study {stored.study}")
        if asked is not None and asked != stored.seeds:
            raise ValueError(f"--seeds: seeds study {name!r} was started with --seeds {','.join(map(str, stored.seeds))}")
        return stored
    if study is None:
        raise ValueError("--study: name the study (or group) to re-run (see `delibctl studies list`)")
    if asked is None:
        raise ValueError("--seeds: give the seeds to run at, e.g. --seeds 7,8,9 or --seeds 7-11")
    cfg = st.stored_config(store, study)
    if cfg is None:
        raise ValueError(f"--study: no study or group named {study!r} in this store")
    plan = sd.plan(name, study, cfg, asked)
    for seed in plan.seeds:
        if store.find_study(plan.member(seed)) is not None:
            raise ValueError(f"{plan.member(seed)!r} exists: choose another name for the seeds study")
    return plan


def _interrupted(ctx: typer.Context, store: Any, plan: Any) -> Any:
    def line() -> str:
        from delibctl.experiments.seeds import trials_saved

        saved, planned = trials_saved(store, plan)
        return (f"interrupted: {saved} of {planned} trials of seeds study {plan.name!r} are saved; "
                f"resume with: {command_line(ctx, 'seeds', plan.name, '--resume')}")

    return line


def register(app: typer.Typer) -> None:
    app.command()(seeds)
