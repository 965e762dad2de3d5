"""``delibctl train`` and ``delibctl evaluate``: batches of trials recorded in the store."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.checks import (
    DEFAULT_PROFILES,
    check_counts,
    check_executor,
    check_name,
    check_number,
    check_seed,
    check_workers,
    executor_option,
    given,
    note_default_profiles,
    refuse_changed,
    refuse_given,
    scheduler_option,
)
from delibctl.cli.config_access import config_difference, load_config
from delibctl.cli.errors import OnInterrupt, fail, user_errors
from delibctl.cli.helptext import PROCESS_CHOICES, SELECTOR_CHOICES
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store

from delibctl.config import DEFAULT
from delibctl.coordination.rules import RULE_NAMES as RULES
from delibctl.parsing import unknown
from delibctl.registry import (
    PROCESSES,
    fixed_selector_names,
    process_names,
    selector_class,
    selector_names,
)

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# The options' defaults are the config's experiment settings (one home for each default).
_PAPER = DEFAULT.experiment

def _fixed(selector: str) -> bool:
    return bool(selector_class(selector).fixed)


def _reads_profiles(selector: str) -> bool:
    return bool(selector_class(selector).reads_profiles)

_CONFIG = typer.Option(None, "--config", help="TOML config (default: the paper's settings; `delibctl config show` prints them).")
_WORKERS = typer.Option(None, "--workers", help="Worker processes (default: the number of cores). Results are identical for any number.")
_EXECUTOR = executor_option()
_SCHEDULER = scheduler_option()
_JSON = typer.Option(False, "--json", help="Print a machine-readable summary instead of tables and progress.")


def new_batch_name(store: ExperienceStore, name: str, command: str, *, default: bool = False) -> str:
    """A new batch's name. A name given (--name) is refused if the store has one of that name
    (every command handles a clash this way): finishing it is --resume, another batch is
    --name. A ``default`` name that is taken gets the first free suffix ``-2``, ``-3``, ...,
    and the command says so."""
    info = store.find_study(name)
    if info is None:
        return name
    runs = store.list_runs(study=name)
    unfinished = any(r.status != "completed" for r in runs)
    hint = f"`delibctl {command} --resume {name}` finishes it, or " if unfinished else ""
    if not default:
        raise ValueError(f"a batch named {name!r} exists: {hint}pass --name for a new one")
    from delibctl.experiments.batch import free_batch_name

    free = free_batch_name(store, name)
    finish = f"; `delibctl {command} --resume {name}` finishes that one" if unfinished else ""
    typer.echo(f"a batch named {name!r} exists: this one is {free} (--name chooses a name){finish}", err=True)
    return free


def _same_config(ctx: typer.Context, config: Optional[Path], batch: Any, **overrides: dict[str, Any]) -> None:
    """--config with --resume: refused unless it is the config the batch was started with."""
    if not given(ctx, "config"):
        return
    difference = config_difference(batch.cfg, load_config(config, **overrides))
    if difference is not None:
        fail(f"--config: batch {batch.name!r} was started with another config ({difference}; stored vs given)")


def train(
    ctx: typer.Context,
    process: str = typer.Option("all", "--process", help=f"{PROCESS_CHOICES}, or all (the paper's three in turn, as experiment 1 does)."),
    trials: int = typer.Option(_PAPER.train_trials, "--trials", help="Trials per process (paper: 180)."),
    profiles: str = typer.Option(DEFAULT_PROFILES, "--profiles", help="Profile set to learn into; an existing set continues from its Q and counts."),
    seed: int = typer.Option(_PAPER.seed, "--seed", help="Study seed: every trial's scene derives from it and the trial index."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Learning rate of Q <- Q + alpha (error - Q), in (0, 1] (default: the config's learning.alpha)."),
    name: Optional[str] = typer.Option(None, "--name", help="Name of this training batch (default: train-<process>[-<profiles>]-s<seed>, the set named unless it is default; -2, -3, ... when taken)."),
    resume: Optional[str] = typer.Option(None, "--resume", help="Finish an interrupted batch (by name): only its missing trials run."),
    config: Optional[Path] = _CONFIG,
    workers: Optional[int] = _WORKERS,
    executor: str = _EXECUTOR,
    scheduler: Optional[str] = _SCHEDULER,
    as_json: bool = _JSON,
) -> None:
    """Experiment 1: learn process profiles by using one predictor at a time.

    Every cycle the chosen process predicts with its deepest chain and every budget it has is
    scored (the deeper chains contain the shallower ones), so Q is learnt for each
    (class, process, budget). A snapshot of the profiles is kept after 1, 3 and 10 trials, then
    every 30 (experiment.early_checkpoints, block_trials).
    """
    if process != "all" and process not in process_names():
        fail(f"--process: {unknown('process', process, (*process_names(), 'all'))}")
    check_counts(("--trials", trials))
    check_seed(seed)
    check_number("--alpha", alpha, low=0, high=1, low_open=True)
    scheduler = _check_batch_options(ctx, profiles, name, workers, executor, scheduler)
    learning = {"alpha": alpha}
    with user_errors() as on_interrupt:
        if resume is not None:
            store, batch = _resume_batch(ctx, "train", resume, config, learning, _train_options, {
                "process": process, "trials": trials, "seed": seed, "profiles": profiles, "alpha": alpha})
        else:
            cfg = load_config(config, learning=learning, experiment={"seed": seed})
            store, batch = _new_train_batch(ctx, cfg, process, trials, seed, profiles, name)
        _run(ctx, store, batch, on_interrupt, (workers, executor, scheduler), as_json, resume is not None)


def _train_options(ctx: typer.Context, batch: Any) -> dict[str, Any]:
    """What a stored train batch was started with, as the values of train's options."""
    plan = batch.plans[0]
    return {"process": "all" if len(batch.plans) > 1 else plan.selector, "trials": plan.trials,
            "seed": plan.seed, "profiles": batch.profile_set, "alpha": batch.cfg.learning.alpha}


def _new_train_batch(ctx: typer.Context, cfg: Any, process: str, trials: int, seed: int, profiles: str,
                     name: Optional[str]) -> tuple[ExperienceStore, Any]:
    from delibctl.experiments.batch import Batch, default_batch_name
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan

    chosen = PROCESSES.builtin_names() if process == "all" else (process,)
    plans = tuple(RunPlan(kind="train", selector=p, seed=seed, stream=TRAIN_STREAM, trials=trials) for p in chosen)
    store = open_store(ctx, write=True)
    batch_name = name or default_batch_name("train", process, seed, profiles)
    batch = Batch(new_batch_name(store, batch_name, "train", default=name is None), "train", cfg, plans,
                  profiles, True)
    return store, batch


def evaluate(
    ctx: typer.Context,
    selector: str = typer.Option("coordinated", "--selector", help=f"{SELECTOR_CHOICES}."),
    profiles: str = typer.Option(DEFAULT_PROFILES, "--profiles", help="Profile set the coordinated selector (or an online policy) reads, or --learn learns into; left out, the set `train` learns into by default (said on stderr)."),
    runs: int = typer.Option(_PAPER.runs, "--runs", help="Runs (paper: 20)."),
    trials: int = typer.Option(_PAPER.trials, "--trials", help="Trials per run (paper: 100)."),
    seed: int = typer.Option(_PAPER.seed, "--seed", help="Study seed."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Budget in ms for a fixed-process selector (default: its largest)."),
    rule: str = typer.Option("tolerance", "--rule", help="Coordinator rule: tolerance (cheapest within --tolerance of the best; experiment 2), best, deadline or quality."),
    tolerance: Optional[float] = typer.Option(None, "--tolerance", help="m of expected error an arm may be behind the best and still count as best (default: the config's learning.tolerance)."),
    deadline_ms: Optional[float] = typer.Option(None, "--deadline-ms", help="For --rule deadline: the best arm whose budget is at most this."),
    quality: Optional[float] = typer.Option(None, "--quality", help="For --rule quality: the fastest arm whose expected error is at most this many metres."),
    learn: bool = typer.Option(False, "--learn", help="Also learn into the profile set (default: profiles are only read)."),
    param: list[str] = typer.Option([], "--param", metavar="KEY=VALUE", help="A parameter of an online policy (repeatable), e.g. --param epsilon=0.2 for epsilon-greedy; see docs/cli.md."),
    score_all_arms: bool = typer.Option(False, "--score-all-arms", help="Also score every other arm each cycle (not acting): the full information `aslib export` and `ope`'s direct method use."),
    name: Optional[str] = typer.Option(None, "--name", help="Name of this evaluation batch (default: evaluate-<selector>[-<profiles>]-s<seed>, -2, -3, ... when taken)."),
    resume: Optional[str] = typer.Option(None, "--resume", help="Finish an interrupted batch (by name)."),
    config: Optional[Path] = _CONFIG,
    workers: Optional[int] = _WORKERS,
    executor: str = _EXECUTOR,
    scheduler: Optional[str] = _SCHEDULER,
    as_json: bool = _JSON,
) -> None:
    """Experiment 2: run a selector for runs x trials and record every trial and sample.

    The coordinated selector picks, each cycle, the cheapest (process, budget) whose learnt
    expected error is within --tolerance of the class's best; the others are the paper's
    controls and two references (oracle: the best arm in hindsight on the evaluation measure;
    perfect: the true path with our planner).
    """
    # The options that say what is run: checked here, compared with a stored batch's by --resume.
    asked: dict[str, Any] = {
        "selector": selector, "runs": runs, "trials": trials, "seed": seed, "profiles": profiles,
        "budget": budget, "rule": rule, "tolerance": tolerance, "deadline_ms": deadline_ms,
        "quality": quality, "learn": learn, "score_all_arms": score_all_arms, "param": param,
    }
    params = _check_evaluate_options(ctx, resume is not None, **asked)
    scheduler = _check_batch_options(ctx, profiles, name, workers, executor, scheduler)
    learning = {"tolerance": tolerance}
    with user_errors() as on_interrupt:
        if resume is not None:
            store, batch = _resume_batch(ctx, "evaluate", resume, config, learning, _evaluate_options, asked)
        else:
            cfg = load_config(config, learning=learning, experiment={"seed": seed})
            store, batch = _new_evaluate_batch(ctx, cfg, params, name, **asked)
        _run(ctx, store, batch, on_interrupt, (workers, executor, scheduler), as_json, resume is not None)


def _check_evaluate_options(ctx: typer.Context, resuming: bool, *, selector: str, runs: int, trials: int, seed: int,
                            budget: Optional[float], rule: str, tolerance: Optional[float],
                            deadline_ms: Optional[float], quality: Optional[float], learn: bool,
                            score_all_arms: bool, param: list[str], **_others: Any) -> tuple[tuple[str, str], ...]:
    """evaluate's own checks, before any work, in the order they are said; the parsed --param.
    ``_others``: evaluate's options these checks do not read (--profiles is checked with --name)."""
    if selector not in selector_names():
        fail(f"--selector: {unknown('selector', selector, selector_names())}")
    if rule not in RULES:
        fail(f"--rule: {unknown('rule', rule, RULES)}")
    check_counts(("--runs", runs), ("--trials", trials))
    check_seed(seed)
    check_number("--budget", budget, low=0, low_open=True)
    check_number("--tolerance", tolerance, low=0)
    check_number("--deadline-ms", deadline_ms, low=0)
    check_number("--quality", quality, low=0)
    if rule == "deadline" and deadline_ms is None:
        fail("--rule deadline needs --deadline-ms")
    if rule == "quality" and quality is None:
        fail("--rule quality needs --quality")
    if selector != "coordinated" and not resuming:  # the rule options are the coordinator's
        not_coordinated = "only for the coordinated selector"
        refuse_given(ctx, {"rule": not_coordinated, "tolerance": not_coordinated,
                           "deadline_ms": not_coordinated, "quality": not_coordinated})
        if not learn and not _reads_profiles(selector):
            refuse_given(ctx, {"profiles": "only for a selector that reads profiles (coordinated, an online "
                                           "policy), or with --learn"})
    if learn and score_all_arms:
        fail("--score-all-arms: not with --learn (learning is from the arm that acted)")
    params = parse_params(selector, param) if not resuming else ()
    if rule != "deadline":
        refuse_given(ctx, {"deadline_ms": "only with --rule deadline"})
    if rule != "quality":
        refuse_given(ctx, {"quality": "only with --rule quality"})
    if rule != "tolerance":
        refuse_given(ctx, {"tolerance": "only with --rule tolerance"})
    if budget is not None and not _fixed(selector) and not resuming:  # resuming: the stored selector's
        fail(f"--budget: only for a fixed-process selector ({', '.join(fixed_selector_names())})")
    return params


def _evaluate_options(ctx: typer.Context, batch: Any) -> dict[str, Any]:
    """What a stored evaluate batch was started with, as the values of evaluate's options."""
    from delibctl.deliberation import build_processes

    plan = batch.plans[0]
    stored_budget = plan.budget_ms
    if given(ctx, "budget") and stored_budget is None and _fixed(plan.selector):
        stored_budget = max(build_processes(batch.cfg)[plan.selector].budgets_ms)  # None: the largest
    return {
        "selector": plan.selector, "runs": len(batch.plans), "trials": plan.trials, "seed": plan.seed,
        "profiles": batch.profile_set or DEFAULT_PROFILES, "budget": stored_budget, "rule": plan.rule.name,
        "tolerance": plan.rule.tolerance, "deadline_ms": plan.rule.deadline_ms,
        "quality": plan.rule.quality, "learn": plan.learn, "score_all_arms": plan.score_all_arms,
        "param": [f"{k}={v}" for k, v in plan.params],
    }


def _new_evaluate_batch(ctx: typer.Context, cfg: Any, params: tuple[tuple[str, str], ...], name: Optional[str], *,
                        selector: str, runs: int, trials: int, seed: int, profiles: str, budget: Optional[float],
                        rule: str, deadline_ms: Optional[float], quality: Optional[float], learn: bool,
                        score_all_arms: bool, **_options: Any) -> tuple[ExperienceStore, Any]:
    """``_options``: evaluate's other options (tolerance, param), which ``cfg`` and ``params`` carry."""
    from delibctl.coordination.selectors import SelectionRule
    from delibctl.experiments.batch import Batch, default_batch_name
    from delibctl.experiments.runs import RunPlan, evaluate_stream

    if budget is not None:  # refused before anything is written, by the check every run makes
        PROCESSES.load(selector).budget_for(cfg.processes, budget, selector)
    sel_rule = SelectionRule(
        rule, cfg.learning.tolerance,
        float("inf") if deadline_ms is None else deadline_ms,
        0.0 if quality is None else quality,
    )
    plans = tuple(
        RunPlan(kind="evaluate", selector=selector, seed=seed, stream=evaluate_stream(r), trials=trials,
                budget_ms=budget, learn=learn, rule=sel_rule, score_all_arms=score_all_arms, params=params)
        for r in range(runs)
    )
    if _reads_profiles(selector) and not learn:
        # Reading first: a missing store or set is an error that writes nothing.
        open_store(ctx, write=False).require_profile_set(profiles)
    store = open_store(ctx, write=True)
    uses = profiles if (_reads_profiles(selector) or learn) else None
    batch_name = name or default_batch_name("evaluate", selector, seed, uses)
    batch = Batch(new_batch_name(store, batch_name, "evaluate", default=name is None), "evaluate", cfg, plans,
                  uses, learn)
    if batch.profile_set is not None:  # once nothing is refused: a mistake stays one line
        note_default_profiles(ctx)
    return store, batch


def _check_batch_options(ctx: typer.Context, profiles: str, name: Optional[str], workers: Optional[int],
                         executor: str, scheduler: Optional[str]) -> Optional[str]:
    """The checks train and evaluate make last, after their own; the scheduler address to use."""
    check_name("--profiles", profiles)
    check_name("--name", name)
    check_workers(workers)
    return check_executor(ctx, executor, scheduler)


def _resume_batch(ctx: typer.Context, kind: str, resume: str, config: Optional[Path], learning: dict[str, Any],
                  stored_options: Callable[[typer.Context, Any], dict[str, Any]],
                  asked: dict[str, Any]) -> tuple[ExperienceStore, Any]:
    """``--resume``: the store and the stored batch, once the options given (``asked``) agree
    with what ``stored_options`` says it was started with, and --config with its config."""
    refuse_given(ctx, {"name": "not with --resume (the batch keeps its name)"})
    store, batch = _resumed(ctx, resume, kind)
    refuse_changed(ctx, f"batch {resume!r}", stored_options(ctx, batch), asked)
    _same_config(ctx, config, batch, learning=learning, experiment={"seed": batch.plans[0].seed})
    return store, batch


def parse_params(selector: str, given: list[str]) -> tuple[tuple[str, str], ...]:
    """``--param KEY=VALUE`` for a selector that takes parameters, checked before anything runs."""
    from delibctl.registry import selector_class

    if not given:
        return ()
    cls = selector_class(selector)
    if not cls.takes_params:
        fail(f"--param: only for a selector that takes parameters (an online policy), not {selector}")
    pairs = []
    for spec in given:
        key, sep, value = spec.partition("=")
        if not sep or not key.strip():
            fail(f"--param: expected KEY=VALUE, got {spec!r}")
        pairs.append((key.strip(), value.strip()))
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        fail(f"--param: {next(k for k in keys if keys.count(k) > 1)!r} given twice")
    try:
        cls.check_params(selector, dict(pairs))
    except ValueError as exc:
        fail(str(exc))
    return tuple(pairs)


def _interrupted_batch(ctx: typer.Context, store: ExperienceStore, batch: Any) -> Callable[[], str]:
    """The line of a ``train`` or ``evaluate`` a signal stopped: what is saved, how to resume."""

    def line() -> str:
        from delibctl.experiments.batch import trials_saved

        if store.find_study(batch.name) is None:
            return f"interrupted: nothing was saved (batch {batch.name!r} had not started); run the command again"
        saved, planned = trials_saved(store, batch)
        return (f"interrupted: {saved} of {planned} trials of batch {batch.name!r} are saved; "
                f"resume with: {command_line(ctx, batch.kind, '--resume', batch.name)}")

    return line


def _resumed(ctx: typer.Context, name: str, kind: str) -> tuple[Any, Any]:
    """The store and the stored batch to finish (made by the command ``kind``); resuming needs
    a store: never create one. A batch of a study is finished by ``reproduce --resume``."""
    from delibctl.experiments.batch import Batch

    store = open_store(ctx, write=False)
    info = store.get_study(name)
    if info.parent is not None:  # a part of something else: what made it finishes it
        parent = store.get_study(info.parent)
        owner = store.get_study(parent.parent) if parent.parent is not None else None
        top = owner.name if owner is not None and owner.kind == "group" else parent.name
        hint = (f"`delibctl reproduce --name {top} --resume` finishes it" if parent.kind in ("study", "group")
                else f"the command that started the {parent.kind} finishes it with --resume")
        raise ValueError(f"{name!r} is part of the {parent.kind} {parent.name!r}: {hint}")
    batch = Batch.from_dict(name, info.config)
    if batch.kind != kind:
        article = "an" if batch.kind[0] in "aeiou" else "a"
        raise ValueError(f"{name!r} is {article} {batch.kind} batch: `delibctl {batch.kind} --resume {name}` finishes it")
    return store, batch


def _run(ctx: typer.Context, store: ExperienceStore, batch: Any, on_interrupt: OnInterrupt,
         where: tuple[Optional[int], str, Optional[str]], as_json: bool, resume: bool) -> None:
    """Run the batch on the executor ``where`` says (workers, executor, scheduler: make_executor's);
    a signal says what of it is saved and how to resume it."""
    from delibctl.experiments.batch import run_batch, trials_saved
    from delibctl.experiments.executor import make_executor

    on_interrupt.say = _interrupted_batch(ctx, store, batch)
    saved, total = trials_saved(store, batch) if resume else (0, sum(p.trials for p in batch.plans))
    with make_executor(*where) as executor, Progress(max(total, 1), batch.name, quiet=as_json, done=saved) as progress:
        outcome = run_batch(store, batch, executor, resume=resume,
                            on_trial=lambda r: progress.advance(r.intercepted),
                            block_trials=batch.cfg.experiment.block_trials if batch.kind == "train" else None,
                            early_checkpoints=batch.cfg.experiment.early_checkpoints)
    summary = store.batch_summary(batch.name)
    summary["physics_steps"] = outcome.physics_steps
    summary["elapsed_s"] = round(outcome.elapsed_s, 3)
    if batch.kind == "evaluate":  # the selector's measures over its runs, as `report` computes them
        from delibctl.experiments.subjects import evaluate_summary

        measures = evaluate_summary(store, batch.name)
        summary["experiment2"], summary["ceiling"] = measures["experiment2"], measures["ceiling"]
    if as_json:
        print_json(summary)
        return
    from delibctl.cli.tables import show_table

    # A run named by its part of the batch's name (02-qualitative: it carries the selector).
    show_table(f"{batch.kind} batch {batch.name}",
               ("run", "trials", "goals", "intercepted %", "reasoning ms / 100 trials"),
               [(run["name"].removeprefix(f"{batch.name}/"), str(run["trials"]), str(run["goals"]),
                 f"{100 * run['intercepted'] / max(run['trials'], 1):.1f}",
                 f"{100 * run['modelled_ms'] / max(run['trials'], 1):,.0f}") for run in summary["runs"]])
    if batch.kind == "evaluate":
        from delibctl.report.tables import EXPERIMENT2_COLUMNS, experiment2_rows, part_caption

        show_table(f"{batch.name}: mean and 95% interval over {len(summary['runs'])} runs", EXPERIMENT2_COLUMNS,
                   experiment2_rows(measures), part_caption(measures))
        typer.echo(f"`delibctl report --study {batch.name}` writes its figures; give --study twice to compare batches")
    if batch.profile_set and batch.learn:
        typer.echo(f"profiles learnt into set {batch.profile_set!r}: see `delibctl profiles show {batch.profile_set}`")
