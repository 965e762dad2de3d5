"""``delibctl ope``: off-policy estimates of a selector's value from another selector's log,
beside the selector's own run on the same scenes."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Optional

import typer

from delibctl.cli.checks import check_number, check_workers
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.experiment_cmds import parse_params
from delibctl.cli.output import print_json
from delibctl.cli.store_access import open_store


def ope(
    ctx: typer.Context,
    log: str = typer.Option(..., "--log", metavar="BATCH", help="An evaluate batch whose samples record propensities (a stochastic selector's: random, an online policy, softmax...)."),
    selector: str = typer.Option(..., "--selector", help="The selector to evaluate (its choice probabilities from the profiles, frozen at its start)."),
    param: list[str] = typer.Option([], "--param", metavar="KEY=VALUE", help="A parameter of the selector (an online policy)."),
    profiles: Optional[str] = typer.Option(None, "--profiles", help="Profile set the selector reads and the doubly robust model uses (default: the log's)."),
    lam: Optional[float] = typer.Option(None, "--lambda", help="m of error one ms of reasoning is worth, in the utility -(error + lambda ms) (default: tolerance / budget range)."),
    on_policy: bool = typer.Option(True, "--on-policy/--no-on-policy", help="Also run the selector itself on the log's scenes (stored as BATCH~SELECTOR) to compare."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Also write a report folder (figure, report.md, report.html, summary.json)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes for the on-policy run."),
    as_json: bool = typer.Option(False, "--json", help="Print the estimates as JSON."),
) -> None:
    """Estimate a selector's mean prediction error, reasoning time and utility per cycle from a
    logged batch, by inverse propensity weighting (IPW), its self-normalised form (SNIPW) and
    the doubly robust estimator (DR), with bootstrap intervals over trials."""
    from delibctl.registry import check_selector, selector_class

    with user_errors():
        check_selector(selector, "--selector")
    params = parse_params(selector, param)
    check_number("--lambda", lam, low=0)
    check_workers(workers)
    if out is not None and out.exists() and not out.is_dir():
        fail(f"--out: {out} exists and is not a directory")
    with user_errors():
        from delibctl.deliberation import build_processes
        from delibctl.experiments import ope as op
        from delibctl.experiments.runs import make_selector, plan_processes

        store = open_store(ctx, write=False)
        batch, data = _read_log(store, log)
        cls = selector_class(selector)
        table_name = profiles or batch.profile_set
        if cls.reads_profiles and table_name is None:
            raise ValueError(f"--profiles: {selector} reads a profile set and the log names none")
        table = store.load_profiles(table_name) if table_name else _empty()
        plan = dataclasses.replace(batch.plans[0], selector=selector, params=params, learn=False, budget_ms=None,
                                   score_all_arms=False)
        processes = build_processes(batch.cfg, names=plan_processes(plan))
        target = make_selector(plan, batch.cfg, processes, table)
        try:
            pi = op.target_matrix(data, target.probabilities)
        except NotImplementedError as exc:
            raise ValueError(f"--selector: {exc} (it needs the true path or its history)") from None
        lam_used = _lambda(lam, target, processes, batch.cfg.learning.tolerance)
        result = op.evaluate(data, pi, table, lam_used)
        result.update(log=log, selector=selector, params=[f"{k}={v}" for k, v in params], profiles=table_name,
                      lambda_m_per_ms=lam_used, logged_by=batch.plans[0].selector)
        if on_policy:
            result["on_policy"] = _on_policy(ctx, store, batch, log, selector, plan, table_name, workers, lam_used)
    if out is not None:
        with user_errors():
            from delibctl.report.ope import build_ope_report

            out.mkdir(parents=True, exist_ok=True)
            build_ope_report(result, out)
    _say(result, selector, out, as_json)


def _read_log(store: Any, log: str) -> tuple[Any, Any]:
    """The evaluate batch ``log`` and what its samples logged (see experiments.ope.log_from_samples)."""
    from delibctl.experiments import ope as op
    from delibctl.experiments.batch import Batch

    batch = Batch.from_dict(log, store.get_study(log).config)
    if batch.kind != "evaluate":
        raise ValueError(f"--log: {log!r} is a {batch.kind} batch; a log is an evaluate batch")
    runs = store.list_runs(study=log)
    data = op.log_from_samples(store.samples_for_runs([r.id for r in runs]))
    return batch, data


def _lambda(lam: Optional[float], target: Any, processes: Any, tolerance: float) -> float:
    """--lambda, else an online policy's own, else the tolerance over the range of the budgets."""
    from delibctl.coordination.policies import OnlinePolicy
    from delibctl.experiments.runs import all_arms

    arms = all_arms(processes)
    budgets = [t for _, t in arms]
    span = max(budgets) - min(budgets) if len(budgets) > 1 else 1.0
    return lam if lam is not None else (
        target.lam if isinstance(target, OnlinePolicy) else tolerance / span)


def _say(result: dict[str, Any], selector: str, out: Optional[Path], as_json: bool) -> None:
    """The estimates (as JSON, or a table with a warning if few cycles chose as ``selector`` would)."""
    if as_json:
        print_json(result)
        return
    _print(result)
    if result["effective_sample_size"] < 0.1 * result["cycles"]:
        typer.echo(f"warning: effective sample size {result['effective_sample_size']:.0f} of {result['cycles']} cycles: "
                   f"the log rarely chose what {selector} would; the estimates are unreliable", err=True)
    if out is not None:
        typer.echo(f"report written to {out}/report.md and {out}/report.html")


def _empty() -> Any:
    from delibctl.coordination.profiles import ProfileTable

    return ProfileTable()


def _on_policy(ctx: typer.Context, store: Any, batch: Any, log: str, selector: str, plan: Any,
               table_name: str | None, workers: Optional[int], lam: float) -> dict[str, Any]:
    """The selector's own run on the log's scenes (the same plans, seeds and trials), stored as
    ``LOG~SELECTOR`` and resumed if it is there; its per-cycle means with the same bootstrap."""
    from delibctl.experiments import ope as op
    from delibctl.experiments.batch import Batch, run_batch
    from delibctl.experiments.executor import make_executor

    name = f"{log}~{selector}"
    plans = tuple(dataclasses.replace(p, selector=selector, params=plan.params, learn=False, budget_ms=None,
                                      score_all_arms=False) for p in batch.plans)
    mine = Batch(name, "evaluate", batch.cfg, plans, table_name if plan.reads_profiles else None, False)
    stored = store.find_study(name)
    if stored is not None and Batch.from_dict(name, stored.config).plans != plans:
        raise ValueError(f"{name!r} is stored with other settings: pass --no-on-policy, or use another selector name")
    writer = open_store(ctx, write=True)
    with make_executor(workers) as executor:
        run_batch(writer, mine, executor, resume=stored is not None)
    runs = writer.list_runs(study=name)
    samples = writer.samples_for_runs([r.id for r in runs], acted_only=True)
    own = op.log_from_samples(samples) if len(samples) else None
    return {"batch": name, **(op.on_policy(own, lam) if own is not None else {})}


def _print(result: dict[str, Any]) -> None:
    from delibctl.cli.tables import show_table
    from delibctl.report.ope import COLUMNS, rows  # the table's rows, the same as the report's

    show_table(f"{result['selector']} estimated from {result['log']} (logged by {result['logged_by']}; "
               f"{result['cycles']} cycles, {result['trials']} trials, effective sample size "
               f"{result['effective_sample_size']:.0f})", COLUMNS, rows(result),
               caption=f"utility = -(error + {result['lambda_m_per_ms']:.3g} x ms); intervals: bootstrap over trials")


def register(app: typer.Typer) -> None:
    app.command()(ope)

