"""``delibctl aslib``: an evaluate batch out as an ASlib scenario, and any ASlib scenario in."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from delibctl.cli.checks import check_number
from delibctl.cli.errors import fail, user_errors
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


@app.command()
def evaluate(
    directory: Path = typer.Argument(..., metavar="DIR", help="An ASlib scenario directory (e.g. a checkout's aslib_data/SAT11-HAND)."),
    bins: int = typer.Option(3, "--bins", metavar="K", help="Equal-frequency bins per feature."),
    selector: str = typer.Option("best", "--selector", help="best (lowest learnt mean per class, pooled fallback), tolerance (the paper's: cheapest within --tolerance of the best, the cost being the second measure) or sbs."),
    measure: Optional[str] = typer.Option(None, "--measure", metavar="NAME", help="Performance measure (default: the scenario's first)."),
    tolerance: float = typer.Option(0.1, "--tolerance", metavar="X", help="--selector tolerance: how far from the best (in the measure's units) still counts as good enough."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Cross-validate the coordinator's selection on an ASlib scenario's cv.arff folds: features
    binned into problem classes, profiles learnt on the training folds; prints the single best
    solver (SBS), the virtual best (VBS), the selector's score and the share of the SBS-VBS gap
    it closes (runtime scenarios in PAR10)."""
    _need_extra()
    if bins < 2:
        fail(f"--bins: must be at least 2, got {bins}")
    check_number("--tolerance", tolerance, low=0)
    with user_errors():
        from delibctl.aslib.scenario import read_scenario
        from delibctl.aslib.select import evaluate as cross_validate

        result = cross_validate(read_scenario(directory), k=bins, rule=selector, measure=measure, tolerance=tolerance)
    if as_json:
        print_json(result.as_dict())
        return
    from delibctl.cli.tables import show_table

    unit = f"PAR10 {result.measure}" if result.par10 else result.measure
    better = "higher" if result.maximize else "lower"
    gap = result.gap_closed
    rows = [
        ("VBS (per instance best, hindsight)", _shown(result.vbs)),
        ("SBS (training folds' best)", _shown(result.sbs)),
        (f"SBS overall ({result.sbs_overall_name})", _shown(result.sbs_overall)),
        (f"selector {result.selector_name}", _shown(result.selector)),
        ("gap closed (SBS-sel)/(SBS-VBS)", "-" if gap is None else f"{gap:.3f}"),
    ]
    show_table(f"{result.scenario}: mean {unit} per instance, test folds ({better} is better)",
               ("", "score"), rows,
               caption=f"{result.instances} instances, {result.algorithms} algorithms, {result.features} features; "
                       f"{bins} bins, {result.classes:.1f} classes per fold on average, {result.repetitions} CV repetition(s)")
