"""``delibctl aslib``: an evaluate batch out as an ASlib scenario, and any ASlib scenario in."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from delibctl.cli.checks import check_number, check_seed
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.helptext import LEARNER_CHOICES
from delibctl.cli.output import print_json
from delibctl.cli.store_access import open_store

app = typer.Typer(help="ASlib (algorithm selection library) scenarios: export a batch, evaluate the coordinator's rule on any scenario.",
                  no_args_is_help=True)

EXTRA_HINT = "the aslib extra is not installed: pip install 'delibctl[aslib]'"


def _need_extra() -> None:
    """liac-arff and PyYAML are an optional extra: say how to get them, in one line."""
    try:
        import arff  # noqa: F401
        import yaml  # noqa: F401
    except ImportError:
        fail(EXTRA_HINT)


def _readme(batch: str, study_seed: int, runs: int, trials: int, instances: int, algorithms: int, folds: int,
            features: str) -> str:
    return f"""ASlib scenario exported by delibctl from evaluate batch {batch!r} (seed {study_seed}; {runs} runs of {trials} trials).

A goalie robot (after Ulam, "The Coordination of Deliberative Reasoning in a Mobile Robot")
chooses every 200 ms cycle one arm: a ball predictor (binary, qualitative, quantitative) and a
time budget. The batch was run with --score-all-arms, so every arm was scored on every cycle.

instances   {instances}: one per cycle, named run<R>-t<T>-c<C> (run index in the batch, trial index, cycle)
algorithms  {algorithms}: one per arm, named <process>@<budget>ms
measures    prediction_error: the prediction's mean distance from the true ball path (m; minimised)
            modelled_time: the reasoning time the arm is modelled to take (ms; minimised)
            both solution_quality: an arm spends its budget, it does not time out
features    {features}: the problem class's bins as integers (0 = the first bin) and/or the
            raw measurements behind them (<feature>_raw: distance m, speed m/s, wall and object
            0/1, direction the cosine towards the goal, arrival s with never = 1e6; '?' for a
            cycle stored before revision 0010), one feature step 'classify' of cost 0 (the
            preprocessor is not charged to the reasoning budget)
cv.arff     {folds} folds; every cycle of one trial (one scene) is in the same fold, trials
            assigned round robin in batch order

Read it back: delibctl aslib evaluate DIR
"""


@app.command()
def export(
    ctx: typer.Context,
    batch: str = typer.Argument(..., help="An evaluate batch run with --score-all-arms."),
    directory: Path = typer.Argument(..., metavar="DIR", help="Scenario directory to write (created if missing)."),
    replace: bool = typer.Option(False, "--replace", help="Overwrite the scenario files of an existing directory."),
    features: str = typer.Option("bins", "--features", help="The ASlib features: bins (the problem class's; default), raw (the percept's measurements behind them: what a learned selector reads) or both."),
) -> None:
    """Write the batch as an ASlib scenario: instance = a cycle, algorithm = an arm, measures =
    prediction error (m) and modelled time (ms); see docs/aslib.md."""
    _need_extra()
    from delibctl.aslib.export import FEATURE_KINDS, SCORE_ALL_ARMS_HINT, build

    if features not in FEATURE_KINDS:
        fail(f"--features: one of {', '.join(FEATURE_KINDS)}, got {features!r}")

    if directory.exists() and not directory.is_dir():
        fail(f"{directory}: not a directory")
    parent = directory.parent if str(directory.parent) else Path(".")
    if not parent.is_dir():
        fail(f"{directory}: directory {parent} does not exist")
    if directory.is_dir() and any(directory.iterdir()) and not replace:
        fail(f"{directory}: not empty: pass --replace to overwrite its scenario files")
    with user_errors():
        from delibctl.experiments.batch import Batch
        from delibctl.perception.layout import layout_of

        store = open_store(ctx, write=False)
        study = store.get_study(batch)
        try:
            plan = Batch.from_dict(batch, study.config)
        except (KeyError, TypeError, ValueError):  # a reproduce study, a replicate group, ...
            raise ValueError(f"{batch}: not an evaluate batch (see `delibctl studies list`)") from None
        if plan.kind != "evaluate":
            raise ValueError(f"{batch}: a {plan.kind} batch, not an evaluate batch: {SCORE_ALL_ARMS_HINT}")
        if not all(p.score_all_arms for p in plan.plans):
            raise ValueError(f"{batch}: was not scored on every arm: {SCORE_ALL_ARMS_HINT}")
        runs = store.list_runs(study=batch)
        samples = store.samples_for_runs([r.id for r in runs], features=features != "bins")
        index_to_id = {r.run_index: r.id for r in runs}
        seeds = {(index_to_id[ri], ti): seed for ri, ti, seed, *_ in store.trial_rows(batch)}
        layout = layout_of(plan.cfg.perception, plan.cfg.world)
        draft = build(batch, samples, {r.id: r.run_index for r in runs}, seeds, layout, features)
        readme = _readme(batch, study.seed, len(runs), max((p.trials for p in plan.plans), default=0),
                         draft.instances, draft.algorithms, draft.folds, features)
        directory.mkdir(exist_ok=True)
        for name, text in {**draft.files, "readme.txt": readme}.items():
            (directory / name).write_text(text, encoding="utf-8")
    typer.echo(f"wrote ASlib scenario {directory}: {draft.instances} instances x {draft.algorithms} algorithms, "
               f"{draft.folds} folds")


def _shown(value: float | None) -> str:
    return "-" if value is None else f"{value:.6g}"


def _gap(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _learners(names: list[str], bins: int, rule: str, tolerance: float, param: list[str]) -> list[Any]:
    """The learners named by --selector (at least one), built with the options that apply to
    them and with every --param KEY=VALUE (each given to every selector named)."""
    from delibctl.registry import LEARNERS
    from delibctl.selection.learner import need_sklearn

    given: dict[str, str] = {}
    for spec in param:
        key, sep, value = spec.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--param: expected KEY=VALUE, got {spec!r}")
        if key.strip() in given:
            raise ValueError(f"--param: {key.strip()!r} given twice")
        given[key.strip()] = value.strip()
    learners = []
    for name in names:
        cls = LEARNERS.load(LEARNERS.check(name, "--selector"))
        if cls.extra == "learn":
            need_sklearn(name)
        text = dict(given)
        if name == "bins":
            text.setdefault("bins", str(bins))
        if name in ("bins", "partition"):
            text.setdefault("rule", rule)
            text.setdefault("tolerance", str(tolerance))
        learners.append(cls.from_params(text))
    return learners


@app.command()
def evaluate(
    ctx: typer.Context,
    directory: Path = typer.Argument(..., metavar="DIR", help="An ASlib scenario directory (e.g. a checkout's aslib_data/SAT11-HAND)."),
    selector: list[str] = typer.Option([], "--selector", metavar="NAME", help=f"A learner of the selection core (repeat for several; default bins, the paper's class table): {LEARNER_CHOICES}; auto is the one chosen by cross-validation inside each training fold, ensemble (recommended) the top learners of that cross-validation voting; `delibctl aslib learners` says what each is."),
    bins: int = typer.Option(3, "--bins", metavar="K", help="bins: equal-frequency bins per feature."),
    rule: str = typer.Option("best", "--rule", help="bins and partition: the rule over each class's profile table: best, or tolerance (the paper's: the cheapest within --tolerance of the best, the cost being the second measure)."),
    tolerance: float = typer.Option(0.1, "--tolerance", metavar="X", help="--rule tolerance: how far from the best (in the measure's units) still counts as good enough."),
    measure: str | None = typer.Option(None, "--measure", metavar="NAME", help="Performance measure (default: the scenario's first)."),
    steps: str | None = typer.Option(None, "--steps", metavar="A,B", help="Feature steps to compute and charge (default: the scenario's default_steps, with what they require)."),
    no_feature_costs: bool = typer.Option(False, "--no-feature-costs", help="Do not charge feature costs (published selector figures charge them)."),
    repetitions: int = typer.Option(1, "--repetitions", metavar="R", help="Fit every fold R times with their own seeds and average (the spread is reported)."),
    seed: int = typer.Option(1, "--seed", help="Seed of the learners' randomness and of auto's inner folds."),
    jobs: int = typer.Option(1, "--jobs", metavar="N", help="Processes for the folds (the folds are independent)."),
    presolve: bool = typer.Option(False, "--presolve", help="Put a pre-solving schedule ahead of each selector (the OASC practice): per outer fold, the algorithms and budgets (up to --presolvers of them, or none) that the training folds' held-out choices say pay best; scored as the OASC validator scores schedules. Runtime scenarios only."),
    presolve_budget: float = typer.Option(0.1, "--presolve-budget", metavar="F", help="--presolve: the largest budget tried, as a fraction of the cutoff (7 budgets from 1% of it up)."),
    presolve_pick: str = typer.Option("best", "--presolve-pick", help="--presolve: best (the pre-solver with the lowest training loss; the default) or 1se (the least, none first, then the smaller budget, within one standard error of it)."),
    presolvers: int = typer.Option(2, "--presolvers", metavar="N", help="--presolve: pre-solvers a schedule may hold, 1 or 2 (the default: one after the other, their budgets from the same grid and together within the largest)."),
    param: list[str] = typer.Option([], "--param", metavar="KEY=VALUE", help="A learner's setting (repeatable; for every --selector given, so each must have it), e.g. --param trees=300, or --param repeats=3 for auto; `aslib learners` lists the settings."),
    as_json: bool = typer.Option(False, "--json", help="Print every figure as JSON."),
) -> None:
    """Cross-validate selectors on an ASlib scenario's cv.arff folds and score them fairly:
    feature costs charged, presolved instances counted, learners fitted on the training folds
    only. Prints the virtual best (VBS), the single best solver (SBS), each selector's score
    and the share of the SBS-VBS gap it closes (runtime scenarios in PAR10)."""
    _need_extra()
    selector = selector or ["bins"]  # the paper's class table when none is named
    _refuse_inapplicable(ctx, selector, rule, presolve)
    if bins < 2:
        fail(f"--bins: must be at least 2, got {bins}")
    check_number("--tolerance", tolerance, low=0)
    check_seed(seed)  # numpy's own refusal of a negative seed named no option
    for option, value in (("--repetitions", repetitions), ("--jobs", jobs)):
        if value < 1:
            fail(f"{option}: must be at least 1, got {value}")
    with user_errors():
        from delibctl.aslib.scenario import read_scenario
        from delibctl.aslib.select import evaluate as cross_validate
        from delibctl.selection.presolve import check_budget, check_entries, check_pick

        check_budget(presolve_budget)  # given or not, before the scenario is read
        check_pick(presolve_pick)
        check_entries(presolvers)

        learners = _learners(selector, bins, rule, tolerance, param)
        scenario = read_scenario(directory)
        wanted = tuple(s.strip() for s in steps.split(",") if s.strip()) if steps is not None else None
        results = [cross_validate(scenario, learner, measure=measure, steps=wanted, charge_costs=not no_feature_costs,
                                  repetitions=repetitions, seed=seed, jobs=jobs,
                                  presolve=presolve_budget if presolve else 0.0, presolve_pick=presolve_pick,
                                  presolve_entries=presolvers)
                   for learner in learners]
    if as_json:
        print_json({**results[0].facts(), "selectors": [r.scores() for r in results]})
        return
    _show(results)


def _refuse_inapplicable(ctx: typer.Context, selectors: list[str], rule: str, presolve: bool) -> None:
    """An option that no selector named reads is refused rather than silently dropped: a run
    would otherwise print figures the user believes were made with it."""
    from delibctl.cli.checks import refuse_given

    if not presolve:
        refuse_given(ctx, {p: "only with --presolve" for p in ("presolve_budget", "presolve_pick", "presolvers")})
    if "bins" not in selectors:
        refuse_given(ctx, {"bins": "only for --selector bins (the --param of other learners sets theirs)"})
    if not {"bins", "partition"} & set(selectors):
        refuse_given(ctx, {p: "only for --selector bins or partition" for p in ("rule", "tolerance")})
    elif rule != "tolerance":
        refuse_given(ctx, {"tolerance": "only with --rule tolerance"})


def _show(results: list[Any]) -> None:
    """The terminal table: the baselines, then one row per selector."""
    first = results[0]
    from delibctl.cli.tables import show_table

    unit = f"PAR10 {first.measure}" if first.par10 and "par10" not in first.measure.lower() else first.measure
    better = "higher" if first.maximize else "lower"
    rows = [
        ("VBS (per instance best, hindsight)", _shown(first.vbs), "", "1"),
        (f"SBS ({first.sbs_name}, best on all instances)", _shown(first.sbs), "", "0"),
        ("SBS of the training folds", _shown(first.sbs_folds), "", _gap(first.gap_of(first.sbs_folds))),
    ]
    for r in results:
        sd = "" if r.selector_sd is None else f"{r.selector_sd:.4g}"
        rows.append((f"selector {r.selector_name}", _shown(r.selector), sd, _gap(r.gap_closed)))
    charged = ("feature costs charged" if first.costs_charged else "no feature costs charged")
    chose = "; ".join(f"{r.learner} chose {', '.join(f'{k} ({v})' for k, v in sorted(r.chosen.items()))}"
                      for r in results if r.chosen)
    pre = "; ".join(f"{r.learner}'s pre-solvers per fold: "
                    f"{', '.join(f'{k} ({v})' for k, v in sorted(r.presolvers.items()))}, "
                    f"{r.solved_by_presolver:g} test instances solved by them" for r in results if r.presolve)
    show_table(f"{first.scenario}: mean {unit} per instance, test folds ({better} is better)",
               ("", "score", "sd", "gap closed"), rows,
               caption=f"{first.instances} instances, {first.algorithms} algorithms, {first.features_used} of "
                       f"{first.features} features ({', '.join(first.steps) or 'all'}); {charged}"
                       f"{f', {first.presolved} presolved' if first.presolved else ''}; {first.cv_repetitions} CV "
                       f"repetition(s) x {first.repetitions} fit(s) (sd: over the fits), seed {first.seed}. Gap closed = "
                       f"(SBS - selector) / (SBS - VBS), negative when worse than the SBS."
                       + (f" {chose}." if chose else "") + (f" {pre}." if pre else ""))


@app.command()
def learners() -> None:
    """The selection core's learners: name, what it needs, and the settings auto tries."""
    import inspect

    from delibctl.cli.tables import show_table
    from delibctl.registry import LEARNERS
    from delibctl.selection.crossval import Auto

    rows = []
    for name in LEARNERS.names():
        cls = LEARNERS.load(name)
        doc = cls.summary or " ".join((cls.__doc__ or "").split())
        grid = "; ".join(", ".join(f"{k}={v}" for k, v in g.items()) or "defaults" for g in cls.grid)
        if not cls.in_auto:  # a chooser of candidates is none; a learner left out is one with also=
            grid = "-" if issubclass(cls, Auto) else f"only with auto's or ensemble's --param also={name}: {grid}"
        settings = ", ".join(f"{n}={p.default}" for n, p in inspect.signature(cls.__init__).parameters.items()
                             if n not in ("self", "choices") and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
        rows.append((name, doc, settings or "-", cls.extra or "-", grid))
    show_table("learners (delibctl aslib evaluate --selector NAME [--param KEY=VALUE])",
               ("name", "what it does", "settings (--param)", "extra", "auto tries"), rows)
