"""``delibctl reproduce`` and ``delibctl report``: the paper's study, end to end."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Optional

import typer

from delibctl.cli.common import Progress, fail, load_config, print_json, settle_imports, user_errors
from delibctl.cli.experiment_cmds import _check_name, _check_workers
from delibctl.cli.store_access import open_store


def reproduce(
    ctx: typer.Context,
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: examples/paper.toml's values, built in)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Study seed (overrides the config's experiment.seed)."),
    quick: bool = typer.Option(False, "--quick", help="A handful of trials (12 per process, 2 runs x 5 trials) to try it out."),
    name: Optional[str] = typer.Option(None, "--name", help="Study name (default: paper-s<seed>, or quick-s<seed> with --quick)."),
    resume: bool = typer.Option(False, "--resume", help="Finish a study of that name that was interrupted."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Override learning.alpha."),
    tolerance: Optional[float] = typer.Option(None, "--tolerance", help="Override learning.tolerance (m)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Override experiment.runs."),
    trials: Optional[int] = typer.Option(None, "--trials", help="Override experiment.trials (per run)."),
    train_trials: Optional[int] = typer.Option(None, "--train-trials", help="Override experiment.train_trials (per process)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    report_dir: Optional[Path] = typer.Option(None, "--report", help="Also write the report folder here."),
    as_json: bool = typer.Option(False, "--json", help="Print the study's summary as JSON."),
) -> None:
    """Re-run the paper's two experiments and print its figures with this project's numbers.

    Experiment 1 trains each predictor in turn (180 trials, a profile snapshot after 1, 3 and
    10 trials, then every 30); experiment 2 runs every selector for 20 runs x 100 trials on the
    same scenes. Everything is recorded in the store under the study's name; `delibctl report`
    draws the figures.
    """
    if seed is not None and seed < 0:
        fail(f"--seed: must be >= 0, got {seed}")
    for option, value in (("--runs", runs), ("--trials", trials), ("--train-trials", train_trials)):
        if value is not None and not 1 <= value <= 1_000_000:
            fail(f"{option}: must be in 1..1000000, got {value}")
    _check_name("--name", name)
    _check_workers(workers)
    with user_errors():
        from delibctl.experiments import study as st
        from delibctl.experiments.batch import run_batch
        from delibctl.experiments.executor import make_executor

        cfg = load_config(config, experiment={"seed": seed}, learning={"alpha": alpha, "tolerance": tolerance})
        if quick:
            cfg = st.quick(cfg)
        given = (("runs", runs), ("trials", trials), ("train_trials", train_trials))
        overrides: dict[str, Any] = {k: v for k, v in given if v is not None}
        if train_trials is not None:  # a shorter training keeps the early checkpoints it reaches
            overrides["early_checkpoints"] = [k for k in cfg.experiment.early_checkpoints if k < train_trials]
        if overrides:
            cfg = cfg.replace("experiment", **overrides)
        study = name or f"{'quick' if quick else 'paper'}-s{cfg.experiment.seed}"
        store = open_store(ctx, write=not resume)  # resuming needs a store: never create one
        exists = store.find_study(st.exp1_name(study)) is not None
        if exists and not resume:
            raise ValueError(f"study {study!r} exists: pass --resume to finish it, or --name for a new study")
        if resume and not exists:
            raise ValueError(f"no study named {study!r} to resume")
        if resume:
            stored = store.get_study(st.exp1_name(study))
            from delibctl.experiments.batch import Batch

            cfg = Batch.from_dict(stored.name, stored.config).cfg
        plan = st.batches(study, cfg)
        executor = make_executor(workers)
        started = time.perf_counter()
        steps = 0
        total = sum(p.trials for b in plan for p in b.plans)
        with executor, Progress(total, study, quiet=as_json) as progress:
            for batch in plan:
                again = resume and store.find_study(batch.name) is not None
                out = run_batch(store, batch, executor, resume=again,
                                on_trial=lambda r: progress.advance(r.intercepted),
                                block_trials=cfg.experiment.block_trials if batch.kind == "train" else None,
                                early_checkpoints=cfg.experiment.early_checkpoints)
                steps += out.physics_steps
        summary = st.study_summary(store, study)
        summary["physics_steps"] = steps
        summary["elapsed_s"] = round(time.perf_counter() - started, 2)
        if report_dir is not None:
            from delibctl.report.build import build_report

            build_report(store, study, report_dir, workers)
    if as_json:
        print_json({k: summary[k] for k in ("study", "experiment2", "comparisons", "claims", "physics_steps", "elapsed_s")})
        return
    print_summary(summary)
    typer.echo(f"study {study!r} recorded; `delibctl report --study {study}` writes the figures")


def print_summary(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    t = Table(title=f"experiment 2 ({summary['study']}): paper vs this project")
    for col in ("selector", "success % (95% CI)", "reasoning ms / 100 trials (95% CI)", "goals", "physical-limit share of failures"):
        t.add_column(col)
    for name, s in summary["experiment2"].items():
        sp, rt = s["success_pct"], s["reasoning_ms_per_100"]
        share = s["physical_limit_share_of_failures"]
        t.add_row(name, f"{sp['mean']:.1f} ({sp['low']:.1f}-{sp['high']:.1f})",
                  f"{rt['mean']:,.0f} ({rt['low']:,.0f}-{rt['high']:,.0f})", str(s["goals_conceded"]),
                  "-" if share != share else f"{100 * share:.0f}%")
    console.print(t)
    c = Table(title="the paper's claims")
    c.add_column("claim")
    c.add_column("holds here")
    c.add_column("evidence")
    for claim in summary["claims"]:
        c.add_row(claim["claim"], {True: "yes", False: "NO", None: "?"}[claim["holds"]], claim["evidence"])
    console.print(c)


def report(
    ctx: typer.Context,
    study: Optional[str] = typer.Option(None, "--study", help="Study to report (default: the most recent)."),
    out: Path = typer.Option(Path("report"), "--out", "-o", help="Folder to write (created if needed)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON too."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Processes drawing the figures (default: the number of cores)."),
) -> None:
    """Write the study's figures (PNG), report.md and report.html from the store."""
    if out.exists() and not out.is_dir():
        fail(f"--out: {out} exists and is not a directory")
    _check_workers(workers)
    with user_errors():
        from delibctl.experiments import study as st
        from delibctl.report.build import FIGURE_MODULES, build_report

        settle_imports(*FIGURE_MODULES)
        store = open_store(ctx, write=False)
        if study is None:
            study = store.latest_study_with_suffix(":exp1")
            if study is None:
                raise ValueError("no study in this store: run `delibctl reproduce` first")
            study = study[: -len(":exp1")]
        elif store.find_study(st.exp1_name(study)) is None:
            raise ValueError(f"no study named {study!r} in this store")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"--out: cannot create {out} ({exc.strerror})") from None
        summary = build_report(store, study, out, workers)
    if as_json:
        print_json({k: summary[k] for k in ("study", "experiment2", "comparisons", "claims")})
        return
    print_summary(summary)
    typer.echo(f"report written to {out}/report.md and {out}/report.html")


def register(app: typer.Typer) -> None:
    app.command()(reproduce)
    app.command()(report)
