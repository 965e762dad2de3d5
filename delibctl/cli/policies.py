"""``delibctl policies``: the online coordination policies on a study's scenes, against the
paper's greedy coordinator."""

from __future__ import annotations

from typing import Any, Optional

import typer

from delibctl.cli.batches import run_batches
from delibctl.cli.checks import check_executor, check_workers, executor_option, scheduler_option
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.experiment_cmds import parse_params
from delibctl.cli.output import print_json
from delibctl.cli.store_access import command_line, open_store


def policies(
    ctx: typer.Context,
    study: str = typer.Option(..., "--study", metavar="NAME", help="A reproduce study or group of replicates (its profiles and scenes)."),
    policy: list[str] = typer.Option([], "--policy", metavar="NAME", help="An online policy, or `learnt` (the coordinator over classes learnt from the study's training samples; repeatable; default: every online policy)."),
    param: list[str] = typer.Option([], "--param", metavar="POLICY.KEY=VALUE", help="A policy's parameter, e.g. ucb1.c=0.05 (repeatable)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    executor: str = executor_option(),
    scheduler: Optional[str] = scheduler_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
) -> None:
    """Evaluate online policies (epsilon-greedy, UCB1, discounted and sliding-window UCB,
    softmax, Thompson) on a study's experiment-2 scenes, from its learnt profiles, paired run for
    run with its greedy coordinator; rerun to finish one that was interrupted."""
    from delibctl.experiments.online import POLICIES
    from delibctl.registry import selector_class, selector_names

    chosen = tuple(policy) or POLICIES
    for name in chosen:
        # An online policy, or a selector fitted from the study's training samples (issue 29).
        if name not in selector_names() or not (selector_class(name).learns_online or selector_class(name).reads_samples):
            fitted = [n for n in selector_names() if selector_class(n).reads_samples]
            fail(f"--policy: {name!r} is not an online policy (choose from {', '.join((*POLICIES, *fitted))})")
    if len(set(chosen)) != len(chosen):
        fail("--policy: a policy is given twice")
    by_policy: dict[str, list[str]] = {}
    for spec in param:
        head, dot, rest = spec.partition(".")
        if not dot or head not in chosen:
            fail(f"--param: expected POLICY.KEY=VALUE for one of {', '.join(chosen)}, got {spec!r}")
        by_policy.setdefault(head, []).append(rest)
    params = {name: parse_params(name, specs) for name, specs in by_policy.items()}
    check_workers(workers)
    scheduler = check_executor(ctx, executor, scheduler)
    with user_errors() as on_interrupt:

        from delibctl.experiments.executor import make_executor
        from delibctl.experiments.online import policy_batches, stored_params

        store = open_store(ctx, write=False)
        batches = policy_batches(store, study, chosen, params)
        for batch in batches:
            was = stored_params(store, batch)
            if was is not None and was != batch.plans[0].params:
                shown = " ".join(f"--param {batch.plans[0].selector}.{k}={v}" for k, v in was) or "no --param"
                raise ValueError(f"{batch.name!r} was run with {shown}: the same parameters finish it")
        store = open_store(ctx, write=True)
        again = command_line(ctx, "policies", "--study", study, *(a for p in chosen for a in ("--policy", p)), *param)

        with make_executor(workers, executor, scheduler) as pool:
            run_batches(store, batches, pool, f"policies {study}", again, on_interrupt, quiet=as_json)
        from delibctl.experiments.summary import study_summary

        summary = study_summary(store, study, robustness=False)
    rows = _rows(summary, chosen)
    if as_json:
        print_json({"study": study, "policies": rows})
        return
    from delibctl.cli.tables import show_table

    show_table(f"online policies on {study}'s scenes vs the greedy coordinator (pooled, paired by run)", COLUMNS,
               [_cells(r) for r in rows])
    typer.echo(f"recorded; `delibctl report --study {study}` shows them beside the paper's selectors")


COLUMNS = ("selector", "runs", "interceptions % (95% CI)", "reasoning ms / 100 trials (95% CI)",
           "vs coordinated (points, p)", "time vs coordinated (ratio, p)")


def _rows(summary: dict[str, Any], chosen: tuple[str, ...]) -> list[dict[str, Any]]:
    e2, comps = summary["experiment2"], summary.get("comparisons", {})
    out = []
    for name in ("coordinated", *chosen):
        if name not in e2:
            continue
        c = comps.get(name, {})
        out.append({"selector": name, **{k: e2[name][k] for k in ("runs", "interceptions_pct", "reasoning_ms_per_100")},
                    # comparisons are coordinated minus the policy: said here as the policy's side
                    "interceptions_diff_pct": -c["interceptions_diff_pct"] if c else None,
                    "interceptions_p": c.get("interceptions_p"), "time_ratio": 1 / c["time_ratio"] if c and c["time_ratio"] else None,
                    "time_p": c.get("time_p")})
    return out


def _cells(r: dict[str, Any]) -> tuple[str, ...]:
    from delibctl.report.markdown import ms_cell, p_cell, pct_cell

    vs = "-" if r["interceptions_diff_pct"] is None else f"{r['interceptions_diff_pct']:+.1f} (p {p_cell(r['interceptions_p'])})"
    tv = "-" if r["time_ratio"] is None else f"{r['time_ratio']:.2f} (p {p_cell(r['time_p'])})"
    return (r["selector"], str(r["runs"]), pct_cell(r["interceptions_pct"]), ms_cell(r["reasoning_ms_per_100"]), vs, tv)


def register(app: typer.Typer) -> None:
    app.command()(policies)
