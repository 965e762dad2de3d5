"""``delibctl sweep``: the paper's study at every point of a grid of config overrides."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.checks import (
    check_counts,
    check_executor,
    check_name,
    check_resumable,
    check_seed,
    check_workers,
    executor_option,
    given,
    scheduler_option,
)
from delibctl.cli.config_access import load_config
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store

if TYPE_CHECKING:
    from delibctl.experiments.sweep import Sweep
    from delibctl.store.interface import ExperienceStore


def sweep(
    ctx: typer.Context,
    name: str = typer.Argument(..., help="The sweep's name; point P is stored as the study NAME@P."),
    grid: list[str] = typer.Option([], "--grid", metavar="KEY=V1,V2,...",
                                   help="A setting and its values, e.g. learning.alpha=0.1,0.3 (repeatable: the "
                                        "points are the cartesian product). Any key of `delibctl config show`."),
    replicates: Optional[int] = typer.Option(None, "--replicates", help="Replicate studies per point (overrides experiment.replicates)."),
    quick: bool = typer.Option(False, "--quick", help="Each point a quick study (12 trials per process, 2 runs x 5 trials)."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config the grid overrides (default: the paper's settings)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Study seed of every point (overrides experiment.seed)."),
    resume: bool = typer.Option(False, "--resume", help="Finish the sweep of that name: the points not yet run, and any interrupted."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    executor: str = executor_option(),
    scheduler: Optional[str] = scheduler_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the sweep's summary as JSON."),
) -> None:
    """Run the paper's study at every point of a grid of settings; `report --study NAME` draws them.

    Every point plays the same scenes (the same study seed), so the points differ by their
    settings alone; each is a study of its own, resumable as a whole with --resume.
    """
    check_name("NAME", name)
    check_workers(workers)
    scheduler = check_executor(ctx, executor, scheduler)
    check_seed(seed)
    check_counts(("--replicates", replicates), high=1000)
    if not grid and not resume:
        fail("--grid: give at least one KEY=V1,V2,... (e.g. --grid learning.alpha=0.1,0.3)")
    with user_errors() as on_interrupt:
        from delibctl.experiments import study as st
        from delibctl.experiments import sweep as sw
        from delibctl.experiments.executor import make_executor

        cfg = load_config(config, experiment={"seed": seed, "replicates": replicates})
        if quick:
            cfg = st.quick(cfg)
        asked = sw.plan(name, cfg, [sw.parse_grid(g) for g in grid]) if grid else None
        store = open_store(ctx, write=not resume)
        plan = _plan(ctx, store, name, asked, cfg, resume)
        on_interrupt.say = _interrupted(ctx, store, plan)
        counts = [_saved(store, p) for p in plan.points]
        with make_executor(workers, executor, scheduler) as pool, \
                Progress(max(sum(p for _, p in counts), 1), name, quiet=as_json, done=sum(s for s, _ in counts)) as bar:
            for point in plan.points:
                group = st.find_group(store, point.name)
                st.run_study(store, point.name, point.cfg, pool, group, resume=st.is_recorded(store, point.name),
                             progress=lambda _total, _saved: contextlib.nullcontext(bar), parent=name)
        store.set_study_status(name, "completed")
        summary = sw.sweep_summary(store, plan)
    if as_json:
        print_json(summary)
        return
    from delibctl.cli.tables import show_table
    from delibctl.report.sweep import SWEEP_COLUMNS, sweep_rows

    show_table(f"sweep {name}: {summary['selector']} at every point", SWEEP_COLUMNS, sweep_rows(summary))
    typer.echo(f"sweep {name!r} recorded; `delibctl report --study {name}` draws it")


def _plan(ctx: typer.Context, store: ExperienceStore, name: str, asked: Sweep | None, cfg: Any, resume: bool) -> Sweep:
    """The sweep to run: with --resume the stored one (what is given must agree with it), else
    the one asked for, recorded once no point's name is taken."""
    from delibctl.experiments import sweep as sw

    stored = sw.find_sweep(store, name)
    check_resumable(store, name, "sweep", stored, resume)
    if stored is not None:
        _same_as_stored(ctx, stored, asked, cfg)
        plan = stored
    else:
        assert asked is not None
        plan = asked
        for point in plan.points:
            if store.find_study(point.name) is not None:
                raise ValueError(f"study {point.name!r} exists: choose another sweep name")
        store.create_study(name=name, config=plan.to_dict(), seed=cfg.experiment.seed, kind="sweep")
    return plan


def _saved(store: ExperienceStore, point: Any) -> tuple[int, int]:
    from delibctl.experiments import study as st

    return st.trials_saved(store, point.name, point.cfg)


def _same_as_stored(ctx: typer.Context, stored: Sweep, asked: Sweep | None, cfg: Any) -> None:
    """``--resume``: what is given must be what the sweep was started with; a difference is
    refused, naming it (the stored plan is what is finished)."""
    from delibctl.cli.config_access import config_difference

    if asked is not None and asked.grid != stored.grid:
        fail(f"--grid: sweep {stored.name!r} was started with "
             + " ".join(f"--grid {k}={','.join(map(str, v))}" for k, v in stored.grid))
    if any(given(ctx, p) for p in ("config", "quick", "seed", "replicates")):
        difference = config_difference(stored.base, cfg)
        if difference is not None:
            fail(f"sweep {stored.name!r} was started with another config ({difference}; stored vs given)")


def _interrupted(ctx: typer.Context, store: ExperienceStore, plan: Sweep) -> Any:
    def line() -> str:
        counts = [_saved(store, p) for p in plan.points]
        saved, planned = sum(s for s, _ in counts), sum(p for _, p in counts)
        return (f"interrupted: {saved} of {planned} trials of sweep {plan.name!r} are saved; "
                f"resume with: {command_line(ctx, 'sweep', plan.name, '--resume')}")

    return line


def register(app: typer.Typer) -> None:
    app.command()(sweep)
