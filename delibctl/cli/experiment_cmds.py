"""``delibctl train`` and ``delibctl evaluate``: batches of trials recorded in the store."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

import typer

from delibctl.cli.common import Progress, check_number, fail, load_config, print_json, user_errors
from delibctl.cli.store_access import command_line, open_store

PROCESSES = ("binary", "qualitative", "quantitative")
SELECTORS = ("coordinated", "binary", "qualitative", "quantitative", "random", "oracle", "perfect")
RULES = ("tolerance", "best", "deadline", "quality")

_CONFIG = typer.Option(None, "--config", help="TOML config (default: the paper's settings, as in examples/paper.toml).")
_WORKERS = typer.Option(None, "--workers", help="Worker processes (default: the number of cores). Results are identical for any number.")
_JSON = typer.Option(False, "--json", help="Print a machine-readable summary instead of tables and progress.")


def _check_name(option: str, name: Optional[str]) -> None:
    """Names are free text (quotes, spaces, unicode, SQL are fine: they are bound, never spliced
    into SQL) but one line of visible text: control characters and line breaks are refused."""
    import unicodedata

    if name is None:
        return
    if (not name.strip() or len(name) > 200
            or any(unicodedata.category(ch) in ("Cc", "Zl", "Zp") for ch in name)):
        fail(f"{option}: must be 1-200 printable characters, got {name!r}")


def _check_workers(workers: Optional[int]) -> None:
    if workers is not None and not 1 <= workers <= 256:
        fail(f"--workers: must be in 1..256, got {workers}")


def _unique_name(store: Any, base: str) -> str:
    if store.find_study(base) is None:
        return base
    k = 2
    while store.find_study(f"{base}-{k}") is not None:
        k += 1
    return f"{base}-{k}"


def train(
    ctx: typer.Context,
    process: str = typer.Option("all", "--process", help="binary, qualitative, quantitative, or all (each in turn, as experiment 1 does)."),
    trials: int = typer.Option(180, "--trials", help="Trials per process (paper: 180)."),
    profiles: str = typer.Option("default", "--profiles", help="Profile set to learn into; an existing set continues from its Q and counts."),
    seed: int = typer.Option(1, "--seed", help="Study seed: every trial's scene derives from it and the trial index."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Learning rate of Q <- Q + alpha (error - Q), in (0, 1] (default: the config's learning.alpha)."),
    name: Optional[str] = typer.Option(None, "--name", help="Name of this training batch (default: train-<process>-s<seed>)."),
    resume: Optional[str] = typer.Option(None, "--resume", help="Finish an interrupted batch (by name): only its missing trials run."),
    config: Optional[Path] = _CONFIG,
    workers: Optional[int] = _WORKERS,
    as_json: bool = _JSON,
) -> None:
    """Experiment 1: learn process profiles by using one predictor at a time.

    Every cycle the chosen process predicts with its deepest chain and every budget it has is
    scored (the deeper chains contain the shallower ones), so Q is learnt for each
    (class, process, budget). A snapshot of the profiles is kept after 1, 3 and 10 trials, then
    every 30 (experiment.early_checkpoints, block_trials).
    """
    if process not in PROCESSES + ("all",):
        fail(f"--process: unknown process {process!r} (choose from {', '.join(PROCESSES)}, all)")
    if not 1 <= trials <= 1_000_000:
        fail(f"--trials: must be in 1..1000000, got {trials}")
    if seed < 0:
        fail(f"--seed: must be >= 0, got {seed}")
    check_number("--alpha", alpha, low=0, high=1, low_open=True)
    _check_name("--profiles", profiles)
    _check_name("--name", name)
    _check_workers(workers)
    with user_errors() as on_interrupt:
        from delibctl.experiments.batch import Batch
        from delibctl.experiments.runs import TRAIN_STREAM, RunPlan

        if resume is not None:
            store, batch = _resumed(ctx, resume)
        else:
            cfg = load_config(config, learning={"alpha": alpha}, experiment={"seed": seed})
            chosen = PROCESSES if process == "all" else (process,)
            plans = tuple(RunPlan("train", p, seed, TRAIN_STREAM, trials) for p in chosen)
            store = open_store(ctx, write=True)
            batch = Batch(_unique_name(store, name or f"train-{process}-s{seed}"), "train", cfg, plans, profiles, True)
        on_interrupt.say = _interrupted_batch(ctx, store, batch)
        _run(store, batch, workers, as_json, resume is not None)


def evaluate(
    ctx: typer.Context,
    selector: str = typer.Option("coordinated", "--selector", help="coordinated, binary, qualitative, quantitative, random, oracle or perfect."),
    profiles: str = typer.Option("default", "--profiles", help="Profile set the coordinated selector reads."),
    runs: int = typer.Option(20, "--runs", help="Runs (paper: 20)."),
    trials: int = typer.Option(100, "--trials", help="Trials per run (paper: 100)."),
    seed: int = typer.Option(1, "--seed", help="Study seed."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Budget in ms for a fixed-process selector (default: its largest)."),
    rule: str = typer.Option("tolerance", "--rule", help="Coordinator rule: tolerance (cheapest within --tolerance of the best; experiment 2), best, deadline or quality."),
    tolerance: Optional[float] = typer.Option(None, "--tolerance", help="m of expected error an arm may be behind the best and still count as best (default: the config's learning.tolerance)."),
    deadline_ms: Optional[float] = typer.Option(None, "--deadline-ms", help="For --rule deadline: the best arm whose budget is at most this."),
    quality: Optional[float] = typer.Option(None, "--quality", help="For --rule quality: the fastest arm whose expected error is at most this many metres."),
    learn: bool = typer.Option(False, "--learn", help="Also learn into the profile set (default: profiles are only read)."),
    name: Optional[str] = typer.Option(None, "--name", help="Name of this evaluation batch (default: evaluate-<selector>-s<seed>)."),
    resume: Optional[str] = typer.Option(None, "--resume", help="Finish an interrupted batch (by name)."),
    config: Optional[Path] = _CONFIG,
    workers: Optional[int] = _WORKERS,
    as_json: bool = _JSON,
) -> None:
    """Experiment 2: run a selector for runs x trials and record every trial and sample.

    The coordinated selector picks, each cycle, the cheapest (process, budget) whose learnt
    expected error is within --tolerance of the class's best; the others are the paper's
    controls and two references (oracle: the best arm in hindsight on the evaluation measure;
    perfect: the true path with our planner).
    """
    if selector not in SELECTORS:
        fail(f"--selector: unknown selector {selector!r} (choose from {', '.join(SELECTORS)})")
    if rule not in RULES:
        fail(f"--rule: unknown rule {rule!r} (choose from {', '.join(RULES)})")
    for option, value in (("--runs", runs), ("--trials", trials)):
        if not 1 <= value <= 1_000_000:
            fail(f"{option}: must be in 1..1000000, got {value}")
    if seed < 0:
        fail(f"--seed: must be >= 0, got {seed}")
    check_number("--budget", budget, low=0, low_open=True)
    check_number("--tolerance", tolerance, low=0)
    check_number("--deadline-ms", deadline_ms, low=0)
    check_number("--quality", quality, low=0)
    if rule == "deadline" and deadline_ms is None:
        fail("--rule deadline needs --deadline-ms")
    if rule == "quality" and quality is None:
        fail("--rule quality needs --quality")
    if budget is not None and selector not in PROCESSES:
        fail(f"--budget: only for a fixed-process selector ({', '.join(PROCESSES)})")
    _check_name("--profiles", profiles)
    _check_name("--name", name)
    _check_workers(workers)
    with user_errors() as on_interrupt:
        from delibctl.coordination.selectors import SelectionRule
        from delibctl.deliberation import build_processes
        from delibctl.experiments.batch import Batch
        from delibctl.experiments.runs import RunPlan, evaluate_stream

        if resume is not None:
            store, batch = _resumed(ctx, resume)
        else:
            cfg = load_config(config, learning={"tolerance": tolerance}, experiment={"seed": seed})
            if budget is not None:
                build_processes(cfg)[selector].links_for(budget)
            sel_rule = SelectionRule(
                rule, cfg.learning.tolerance,
                float("inf") if deadline_ms is None else deadline_ms,
                0.0 if quality is None else quality,
            )
            plans = tuple(
                RunPlan("evaluate", selector, seed, evaluate_stream(r), trials, budget, learn, sel_rule)
                for r in range(runs)
            )
            if selector == "coordinated" and not learn:
                # Reading first: a missing store or set is an error that writes nothing.
                if profiles not in {n for n, *_ in open_store(ctx, write=False).profile_set_names()}:
                    raise ValueError(f"no profile set named {profiles!r}: run `delibctl train --profiles {profiles}` first")
            store = open_store(ctx, write=True)
            batch = Batch(_unique_name(store, name or f"evaluate-{selector}-s{seed}"), "evaluate", cfg, plans,
                          profiles if (selector == "coordinated" or learn) else None, learn)
        on_interrupt.say = _interrupted_batch(ctx, store, batch)
        _run(store, batch, workers, as_json, resume is not None)


def _interrupted_batch(ctx: typer.Context, store: Any, batch: Any) -> Callable[[], str]:
    """The line of a ``train`` or ``evaluate`` a signal stopped: what is saved, how to resume."""

    def line() -> str:
        from delibctl.experiments.batch import trials_saved

        if store.find_study(batch.name) is None:
            return f"interrupted: nothing was saved (batch {batch.name!r} had not started); run the command again"
        saved, planned = trials_saved(store, batch)
        return (f"interrupted: {saved} of {planned} trials of batch {batch.name!r} are saved; "
                f"resume with: {command_line(ctx, batch.kind, '--resume', batch.name)}")

    return line


def _resumed(ctx: typer.Context, name: str) -> tuple[Any, Any]:
    """The store and the stored batch to finish; resuming needs a store: never create one."""
    from delibctl.experiments.batch import Batch

    store = open_store(ctx, write=False)
    return store, Batch.from_dict(name, store.get_study(name).config)


def _run(store: Any, batch: Any, workers: Optional[int], as_json: bool, resume: bool) -> None:
    from delibctl.experiments.batch import run_batch
    from delibctl.experiments.executor import make_executor

    total = sum(p.trials for p in batch.plans)
    if resume:
        total -= sum(len(store.done_trial_indices(r.id)) for r in (store.find_run(batch.run_name(i)) for i in range(len(batch.plans))) if r)
    with make_executor(workers) as executor, Progress(max(total, 1), batch.name, quiet=as_json) as progress:
        outcome = run_batch(store, batch, executor, resume=resume,
                            on_trial=lambda r: progress.advance(r.intercepted),
                            block_trials=batch.cfg.experiment.block_trials if batch.kind == "train" else None,
                            early_checkpoints=batch.cfg.experiment.early_checkpoints)
    summary = store.batch_summary(batch.name)
    summary["physics_steps"] = outcome.physics_steps
    summary["elapsed_s"] = round(outcome.elapsed_s, 3)
    if as_json:
        print_json(summary)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{batch.kind} batch {batch.name}")
    for col in ("run", "selector", "trials", "intercepted", "goals", "interceptions %", "reasoning ms / 100 trials"):
        table.add_column(col)
    for run in summary["runs"]:
        n = max(run["trials"], 1)
        table.add_row(run["name"], run["selector"], str(run["trials"]), str(run["intercepted"]), str(run["goals"]),
                      f"{100 * run['intercepted'] / n:.1f}", f"{100 * run['modelled_ms'] / n:,.0f}")
    Console().print(table)
    if batch.profile_set and batch.learn:
        typer.echo(f"profiles learnt into set {batch.profile_set!r}: see `delibctl profiles show {batch.profile_set}`")
