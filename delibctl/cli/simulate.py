"""``delibctl simulate``: run one trial and show what the goalie thought, cycle by cycle."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

if TYPE_CHECKING:
    from delibctl.config import Config
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.perception.layout import ClassLayout

from delibctl.cli.checks import (
    DEFAULT_PROFILES,
    check_number,
    check_output_path,
    check_seed,
    given,
    note_default_profiles,
)
from delibctl.cli.config_access import load_config
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.helptext import PROCESS_CHOICES, SELECTOR_CHOICES
from delibctl.cli.output import print_json

from delibctl.registry import fixed_selector_names, process_names, selector_class, selector_names
from delibctl.parsing import unknown


def simulate(
    ctx: typer.Context,
    seed: int = typer.Option(0, "--seed", help="Trial seed: the same seed replays the identical trial."),
    process: str = typer.Option("quantitative", "--process", help=f"Ball predictor: {PROCESS_CHOICES}."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Time budget in ms (binary 10; qualitative 20/30/40; quantitative 40/70/100). Default: the largest."),
    selector: Optional[str] = typer.Option(None, "--selector", help=f"Who chooses the predictor each cycle: {SELECTOR_CHOICES} (coordinated reads --profiles; a process name is the same as --process)."),
    profiles: Optional[str] = typer.Option(None, "--profiles", help=f"Profile set the coordinated selector reads (see `delibctl profiles list`); left out, {DEFAULT_PROFILES!r}, the set `train` learns into by default (said on stderr)."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: the paper's settings)."),
    as_json: bool = typer.Option(False, "--json", help="Print the trial as JSON instead of a table."),
    trajectory: Optional[Path] = typer.Option(None, "--trajectory", help="Write every physics step to this CSV."),
    events: Optional[Path] = typer.Option(None, "--events", help="Write every ball collision to this CSV."),
    render: Optional[Path] = typer.Option(None, "--render", help="Draw the trial to a .png (or animate it to a .gif)."),
) -> None:
    """Run one trial and print its outcome and every 200 ms cycle.

    Each cycle the goalie classifies the situation (one of 216 problem classes by default), runs
    the predictor for its time budget, acts on the plan once that time has passed, and scores
    the arm by the evaluation measure (by default, how far the goalie doing what it planned
    misses the ball).
    """
    check_seed(seed)
    chosen_selector, profiles = _chosen_selector(ctx, process, selector, budget, profiles)
    check_number("--budget", budget, low=0, low_open=True)
    check_output_path(trajectory, (".csv",))
    check_output_path(events, (".csv",))
    check_output_path(render, (".png", ".gif"))
    with user_errors():
        cfg = load_config(config)
        from delibctl.coordination.selectors import SelectionRule
        from delibctl.deliberation import build_processes
        from delibctl.experiments.runs import RunPlan, make_selector, plan_processes
        from delibctl.trial import run_trial

        table = _profile_table(ctx, cfg, profiles)
        plan = RunPlan(kind="evaluate", selector=chosen_selector, seed=0, stream=0, trials=1, budget_ms=budget,
                       learn=False, rule=SelectionRule("tolerance", cfg.learning.tolerance))
        processes = build_processes(cfg, names=plan_processes(plan))
        result = run_trial(cfg, seed, make_selector(plan, cfg, processes, table), processes,
                           record_trajectory=trajectory is not None or render is not None)
    _write_csvs(result, cfg.world.dt, trajectory, events)
    if render is not None:
        from delibctl.report.render import render_gif, render_png

        (render_gif if render.suffix.lower() == ".gif" else render_png)(cfg.world, result, render)
    from delibctl.perception.layout import layout_of

    layout = layout_of(cfg.perception, cfg.world)
    if as_json:
        print_json(trial_summary(result, layout))
    else:
        _print_table(result, layout)
    _say_written(result, trajectory, events, render, err=as_json)


def _chosen_selector(ctx: typer.Context, process: str, selector: Optional[str], budget: Optional[float],
                     profiles: Optional[str]) -> tuple[str, Optional[str]]:
    """Who chooses the predictor (--selector, else --process), checked with --budget and --profiles;
    and the profile set it reads (None: none)."""
    if process not in process_names():
        fail(f"--process: {unknown('process', process, process_names())}")
    if selector is not None and selector not in selector_names():
        fail(f"--selector: {unknown('selector', selector, selector_names())}")
    if selector is not None and given(ctx, "process"):
        fail("--process: not with --selector (give the process as the selector)")
    chosen_selector = selector or process
    kind = selector_class(chosen_selector)
    if budget is not None and not kind.fixed:
        fail(f"--budget: only for a fixed-process selector ({', '.join(fixed_selector_names())})")
    if profiles is not None and not kind.reads_profiles:
        fail(f"--profiles: only for a selector that reads profiles (such as coordinated), not {chosen_selector}")
    if kind.reads_profiles and profiles is None:
        profiles = DEFAULT_PROFILES  # said once the set is found (a mistake stays one line)
    return chosen_selector, profiles


def _profile_table(ctx: typer.Context, cfg: Config, profiles: Optional[str]) -> ProfileTable:
    """The profile set the selector reads (none: an empty table), refused if its provenance
    does not match this config's class layout."""
    from delibctl.coordination.profiles import ProfileTable

    if profiles is None:
        return ProfileTable()
    from delibctl.cli.store_access import open_store
    from delibctl.coordination.provenance import Provenance, difference
    from delibctl.perception.layout import layout_of

    with open_store(ctx, write=False) as store:
        store.require_profile_set(profiles)
        here = Provenance.of(layout_of(cfg.perception, cfg.world).describe(), None, None)
        why = difference(store.profile_provenance(profiles), here, learning=False)
        if why is not None:
            raise ValueError(f"--profiles: profile set {profiles!r} was {why}")
        table = store.load_profiles(profiles)
    note_default_profiles(ctx)
    return table


def _write_csvs(result: Any, dt: float, trajectory: Optional[Path], events: Optional[Path]) -> None:
    """--trajectory: every physics step; --events: every ball collision (at step x dt seconds)."""
    if trajectory is not None:
        with trajectory.open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(["t", "ball_x", "ball_y", "ball_vx", "ball_vy", "robot_x", "robot_y", "robot_vx", "robot_vy"])
            out.writerows([repr(v) for v in row] for row in result.trajectory)
    if events is not None:
        with events.open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(["t", "hit", "normal_x", "normal_y", "vx_before", "vy_before", "vx_after", "vy_after"])
            for e in result.events:
                out.writerow([repr(e.step * dt), e.kind, *map(repr, e.normal), *map(repr, e.velocity_before), *map(repr, e.velocity_after)])


def _say_written(result: Any, trajectory: Optional[Path], events: Optional[Path], render: Optional[Path],
                 err: bool) -> None:
    """One line per file written, saying what is in it (on stderr under --json: stdout is the JSON)."""
    what = f"trial seed {result.seed}, {result.outcome} after {result.duration_s:.2f} s"
    lines = []
    if trajectory is not None:
        lines.append(f"wrote {trajectory} ({len(result.trajectory)} physics steps of {what})")
    if events is not None:
        lines.append(f"wrote {events} ({len(result.events)} ball collisions of {what})")
    if render is not None:
        drawn = "animated" if render.suffix.lower() == ".gif" else "drawn"
        lines.append(f"wrote {render} ({what}, {drawn}; {render.stat().st_size / 1024:,.0f} KB)")
    for line in lines:
        typer.echo(line, err=err)


def trial_summary(result, layout: ClassLayout) -> dict:  # type: ignore[no-untyped-def]
    return {
        "seed": result.seed,
        "outcome": result.outcome,
        "duration_s": result.duration_s,
        "steps": result.steps,
        "modelled_ms": result.modelled_ms,
        "cycles": [
            {
                "cycle": c.cycle, "t": c.t, "problem_class": c.problem_class,
                "class_label": layout.label(c.problem_class), "process": c.process, "budget_ms": c.budget_ms,
                "error_m": c.error, "modelled_ms": c.modelled_ms, "wall_ms": c.wall_ms,
                "collisions": c.collisions, "planned": c.planned,
            }
            for c in result.cycles
        ],
    }


def _print_table(result, layout: ClassLayout) -> None:  # type: ignore[no-untyped-def]
    from delibctl.cli.tables import show_labelled

    columns = ["cycle", "t (s)", "class", "process", "budget ms", "error (m)", "modelled ms", "wall ms", "plan"]
    rows = [[str(c.cycle), f"{c.t:.1f}", str(c.problem_class), c.process, f"{c.budget_ms:g}", f"{c.error:.3f}",
             f"{c.modelled_ms:g}", f"{c.wall_ms:.2f}", "yes" if c.planned else "-"] for c in result.cycles]
    title = f"trial seed {result.seed}: {result.outcome} after {result.duration_s:.2f} s"
    show_labelled(title, columns, rows, 2, layout.label, caption=f"class: {'/'.join(layout.names)}")
    typer.echo(f"outcome: {result.outcome}; cycles {len(result.cycles)}; "
               f"modelled reasoning {result.modelled_ms:g} ms; physics steps {result.steps}")
