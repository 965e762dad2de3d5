"""``delibctl simulate``: run one trial and show what the goalie thought, cycle by cycle."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Optional

import typer

from delibctl.cli.common import check_number, check_output_path, fail, load_config, print_json, user_errors

PROCESSES = ("binary", "qualitative", "quantitative")


def simulate(
    seed: int = typer.Option(0, "--seed", help="Trial seed: the same seed replays the identical trial."),
    process: str = typer.Option("quantitative", "--process", help="Ball predictor: binary, qualitative or quantitative."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Time budget in ms (binary 10; qualitative 20/30/40; quantitative 40/70/100). Default: the largest."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: the paper's settings)."),
    as_json: bool = typer.Option(False, "--json", help="Print the trial as JSON instead of a table."),
    trajectory: Optional[Path] = typer.Option(None, "--trajectory", help="Write every physics step to this CSV."),
    events: Optional[Path] = typer.Option(None, "--events", help="Write every ball collision to this CSV."),
    render: Optional[Path] = typer.Option(None, "--render", help="Draw the trial to a .png (or animate it to a .gif)."),
) -> None:
    """Run one trial with a fixed predictor and print its outcome and every 200 ms cycle.

    Each cycle the goalie classifies the situation (one of 72 problem classes), runs the
    predictor for its time budget, acts on the plan once that time has passed, and scores the
    prediction against where the ball really is at the cycle's end.
    """
    if seed < 0:
        fail(f"--seed: must be >= 0, got {seed}")
    if process not in PROCESSES:
        fail(f"--process: unknown process {process!r} (choose from {', '.join(PROCESSES)})")
    check_number("--budget", budget, low=0, low_open=True)
    check_output_path(trajectory, (".csv",))
    check_output_path(events, (".csv",))
    check_output_path(render, (".png", ".gif"))
    with user_errors():
        cfg = load_config(config)
        from delibctl.coordination.selectors import FixedSelector
        from delibctl.deliberation import build_processes
        from delibctl.trial import run_trial

        processes = build_processes(cfg)
        chosen = processes[process].budgets_ms[-1] if budget is None else budget
        processes[process].links_for(chosen)
        result = run_trial(cfg, seed, FixedSelector(process, chosen), processes,
                           record_trajectory=trajectory is not None or render is not None)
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
                out.writerow([repr(e.step * cfg.world.dt), e.kind, *map(repr, e.normal), *map(repr, e.velocity_before), *map(repr, e.velocity_after)])
    if render is not None:
        from delibctl.report.render import render_gif, render_png

        (render_gif if render.suffix.lower() == ".gif" else render_png)(cfg.world, result, render)
    if as_json:
        print_json(trial_summary(result))
        return
    _print_table(result)


def trial_summary(result) -> dict:  # type: ignore[no-untyped-def]
    return {
        "seed": result.seed,
        "outcome": result.outcome,
        "duration_s": result.duration_s,
        "steps": result.steps,
        "modelled_ms": result.modelled_ms,
        "cycles": [
            {
                "cycle": c.cycle, "t": c.t, "problem_class": c.problem_class,
                "class_label": _label(c.problem_class), "process": c.process, "budget_ms": c.budget_ms,
                "error_m": c.error, "modelled_ms": c.modelled_ms, "wall_ms": c.wall_ms,
                "collisions": c.collisions, "planned": c.planned,
            }
            for c in result.cycles
        ],
    }


def _label(index: int) -> str:
    from delibctl.perception import ProblemClass

    return ProblemClass.from_index(index).label


def _print_table(result) -> None:  # type: ignore[no-untyped-def]
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"trial seed {result.seed}: {result.outcome} after {result.duration_s:.2f} s")
    for col in ("cycle", "t (s)", "problem class", "process", "budget (ms)", "error (m)", "modelled (ms)", "wall (ms)", "plan"):
        table.add_column(col, justify="right" if col not in ("problem class", "process") else "left")
    for c in result.cycles:
        table.add_row(
            str(c.cycle), f"{c.t:.1f}", f"{c.problem_class:2d} {_label(c.problem_class)}", c.process,
            f"{c.budget_ms:g}", f"{c.error:.3f}", f"{c.modelled_ms:g}", f"{c.wall_ms:.2f}",
            "yes" if c.planned else "-",
        )
    console = Console()
    console.print(table)
    console.print(f"outcome: [bold]{result.outcome}[/bold]; cycles {len(result.cycles)}; "
                  f"modelled reasoning {result.modelled_ms:g} ms; physics steps {result.steps}")
