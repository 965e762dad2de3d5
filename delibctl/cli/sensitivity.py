"""``delibctl sensitivity``: the coordinator on wrong (noisy) and incomplete (thinned) profiles."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.checks import check_counts, check_name, check_seed, check_workers, given, refuse_changed
from delibctl.cli.config_access import config_difference, load_config
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store
from delibctl.config import DEFAULT

if TYPE_CHECKING:
    from delibctl.experiments.sensitivity import Sensitivity
    from delibctl.store.interface import ExperienceStore

_PAPER = DEFAULT.experiment  # --runs, --trials and --seed default to the config's experiment settings
DEFAULT_NOISE = "0,0.05,0.1,0.2"
DEFAULT_MISSING = "0,0.25,0.5,0.75"


def sensitivity(
    ctx: typer.Context,
    profiles: str = typer.Option(..., "--profiles", help="The learnt profile set to degrade (it is only read)."),
    noise: str = typer.Option(DEFAULT_NOISE, "--noise", metavar="SD,...",
                              help="Standard deviations (m) of the Gaussian noise added to every Q (clipped at 0)."),
    missing: str = typer.Option(DEFAULT_MISSING, "--missing", metavar="F,...",
                                help="Fractions (in [0, 1]) of the set's class entries removed at random."),
    runs: int = typer.Option(_PAPER.runs, "--runs", help="Runs per level (paper: 20)."),
    trials: int = typer.Option(_PAPER.trials, "--trials", help="Trials per run (paper: 100)."),
    seed: int = typer.Option(_PAPER.seed, "--seed", help="Seed of the scenes (the same at every level) and of the degradations."),
    name: Optional[str] = typer.Option(None, "--name", help="The study's name (default: sensitivity-<profiles>-s<seed>)."),
    resume: bool = typer.Option(False, "--resume", help="Finish the sensitivity study of that name (nothing is redone)."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: the paper's settings; learning.tolerance is the rule's)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores). Results are identical for any number."),
    as_json: bool = typer.Option(False, "--json", help="Print the study's summary as JSON."),
) -> None:
    """Evaluate the coordinator on degraded copies of a profile set; `report --study NAME` draws it.

    Each noise level adds Gaussian noise of that standard deviation to every Q (clipped at 0:
    an error is never negative); each missing level removes that fraction of the class entries,
    so the pooled fallback and the default arm decide. Level 0 is the set itself, evaluated
    once. Every level plays the same scenes (the same seed, runs and trials), so each is
    tested against level 0 run for run. Each degraded copy is stored as the profile set
    PROFILES~noise=SD,seed=S (or ~missing=F), each level's evaluation as the evaluate batch
    NAME~noise=SD (NAME~baseline for level 0).
    """
    from delibctl.experiments import sensitivity as sv

    check_name("--profiles", profiles)
    check_name("--name", name)
    check_workers(workers)
    check_counts(("--runs", runs), ("--trials", trials))
    check_seed(seed)
    try:
        noise_levels = sv.parse_levels("--noise", noise, fraction=False)
        missing_levels = sv.parse_levels("--missing", missing, fraction=True)
    except sv.SensitivityError as exc:
        fail(str(exc))
    study = name or f"sensitivity-{profiles}-s{seed}"
    with user_errors() as on_interrupt:
        from delibctl.experiments.executor import make_executor

        cfg = load_config(config, experiment={"seed": seed})
        store, plan, original = _plan(ctx, study, resume, profiles, noise_levels, missing_levels, runs, trials, seed, cfg)
        on_interrupt.say = _interrupted(ctx, store, plan)
        left = sv.trials_left(store, plan)
        planned = len(plan.levels) * plan.runs * plan.trials
        with make_executor(workers) as executor, Progress(max(planned, 1), study, quiet=as_json, done=planned - left) as bar:
            sv.run_sensitivity(store, plan, original, executor, on_trial=lambda r: bar.advance(r.intercepted))
        summary = sv.sensitivity_summary(store, plan)
    if as_json:
        print_json(summary)
        return
    from delibctl.cli.tables import show_table
    from delibctl.report.sensitivity import SENSITIVITY_COLUMNS, sensitivity_rows

    show_table(f"sensitivity {study}: {summary['selector']} on degraded copies of {profiles!r}",
               SENSITIVITY_COLUMNS, sensitivity_rows(summary))
    typer.echo(f"sensitivity study {study!r} recorded; `delibctl report --study {study}` draws it")


def _plan(ctx: typer.Context, study: str, resume: bool, profiles: str, noise: tuple[float, ...],
          missing: tuple[float, ...], runs: int, trials: int, seed: int,
          cfg: Any) -> tuple[ExperienceStore, Sensitivity, Any]:
    """The store, the plan (the stored one with --resume, else a new one) and the original
    profile table, once the plan can be started or finished."""
    from delibctl.experiments import sensitivity as sv

    reader = open_store(ctx, write=False) if resume else None
    if resume:
        assert reader is not None
        plan = sv.find_sensitivity(reader, study)
        if plan is None:
            raise ValueError(f"no sensitivity study named {study!r} to resume")
        _same_as_stored(ctx, plan, profiles, noise, missing, runs, trials, seed, cfg)
        original = sv.check_can_resume(reader, plan)
        store = reader
    else:
        # Reading first: an unknown set, a clash or a missing store writes nothing.
        with open_store(ctx, write=False) as probe:
            original = probe.load_profiles(profiles)
            plan = sv.Sensitivity(study, profiles, cfg, runs, trials, noise, missing,
                                  sv.table_digest(original))
            sv.check_can_start(probe, plan, original)
        store = open_store(ctx, write=True)
    return store, plan, original


def _same_as_stored(ctx: typer.Context, plan: Sensitivity, profiles: str, noise: tuple[float, ...],
                    missing: tuple[float, ...], runs: int, trials: int, seed: int, cfg: Any) -> None:
    """``--resume``: what is given must be what the study was started with (the stored plan is
    what is finished); a difference is refused, naming the stored value."""
    if profiles != plan.profiles:
        fail(f"--profiles: sensitivity study {plan.name!r} was started with {plan.profiles!r}, not {profiles!r}")
    refuse_changed(ctx, f"sensitivity study {plan.name!r}",
                   {"noise": _levels(plan.noise), "missing": _levels(plan.missing), "runs": plan.runs,
                    "trials": plan.trials, "seed": plan.seed},
                   {"noise": _levels(noise), "missing": _levels(missing), "runs": runs, "trials": trials, "seed": seed})
    if given(ctx, "config"):
        difference = config_difference(plan.cfg, cfg)
        if difference is not None:
            fail(f"--config: sensitivity study {plan.name!r} was started with another config ({difference}; stored vs given)")


def _levels(values: tuple[float, ...]) -> str:
    return ",".join(f"{v:g}" for v in values)


def _interrupted(ctx: typer.Context, store: ExperienceStore, plan: Sensitivity) -> Any:
    def line() -> str:
        from delibctl.experiments.sensitivity import trials_left

        planned = len(plan.levels) * plan.runs * plan.trials
        if store.find_study(plan.name) is None:
            return f"interrupted: nothing was saved (sensitivity study {plan.name!r} had not started); run the command again"
        saved = planned - trials_left(store, plan)
        return (f"interrupted: {saved} of {planned} trials of sensitivity study {plan.name!r} are saved; resume with: "
                f"{command_line(ctx, 'sensitivity', '--profiles', plan.profiles, '--name', plan.name, '--resume')}")

    return line


def register(app: typer.Typer) -> None:
    app.command()(sensitivity)
