"""``delibctl studies``: what is stored, one line per thing `report --study` accepts."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.common import fail, print_json, user_errors
from delibctl.cli.runs import DEFAULT_LIMIT, hidden_note, newest
from delibctl.cli.store_access import open_store

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

app = typer.Typer(help="Studies, groups of replicates and one's own train/evaluate batches.", no_args_is_help=True)


def _contents(store: ExperienceStore, subject: Any) -> str:
    """What a subject holds, in a few words (from its stored plan)."""
    from delibctl.experiments import study as st
    from delibctl.experiments.batch import Batch

    if subject.kind == "group":
        group = st.find_group(store, subject.name)
        return f"{len(group.members)} replicates" if group is not None else ""
    if subject.kind == "sweep":
        from delibctl.experiments.sweep import find_sweep

        sweep = find_sweep(store, subject.name)
        return "" if sweep is None else f"{len(sweep.points)} points of " + " x ".join(k for k, _ in sweep.grid)
    if subject.kind == "sensitivity":
        from delibctl.experiments.sensitivity import find_sensitivity

        plan = find_sensitivity(store, subject.name)
        return "" if plan is None else (f"{len(plan.levels)} levels of {plan.profiles!r} x {plan.runs} runs x "
                                        f"{plan.trials} trials, seed {plan.seed}")
    name = st.exp1_name(subject.name) if subject.kind == "study" else subject.name
    batch = Batch.from_dict(name, store.get_study(name).config)
    e = batch.cfg.experiment
    if subject.kind == "study":
        return f"{len(e.selectors)} selectors x {e.runs} runs x {e.trials} trials, seed {e.seed}"
    plan = batch.plans[0]
    if subject.kind == "train":
        return f"{', '.join(p.selector for p in batch.plans)} x {plan.trials} trials, seed {plan.seed}"
    return f"{plan.selector} x {len(batch.plans)} runs x {plan.trials} trials, seed {plan.seed}"


@app.command("list")
def list_studies(
    ctx: typer.Context,
    kind: Optional[str] = typer.Option(None, "--kind", help="Only this kind: study, group, train, evaluate, sweep or sensitivity."),
    limit: Optional[int] = typer.Option(None, "--limit", help=f"Show the newest N; 0: all (default {DEFAULT_LIMIT} in a table, all with --json)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Everything `delibctl report --study NAME` can report, newest last."""
    from delibctl.experiments.subjects import KINDS, listing

    if kind is not None and kind not in KINDS:
        fail(f"--kind: unknown kind {kind!r} (choose from {', '.join(KINDS)})")
    if limit is not None and limit < 0:
        fail(f"--limit: must be >= 0, got {limit}")
    with user_errors():
        with open_store(ctx, write=False) as store:
            subjects = [s for s in listing(store) if kind is None or s.kind == kind]
            shown = newest(subjects, DEFAULT_LIMIT if limit is None and not as_json else limit)
            rows = [(s, _contents(store, s)) for s in shown]
    if as_json:
        print_json([{"name": s.name, "kind": s.kind, "status": s.status, "created": s.created, "contents": c}
                    for s, c in rows])
        return
    from delibctl.cli.tables import show_table

    show_table("stored (report any with `delibctl report --study NAME`)", ("name", "kind", "status", "started", "contents"),
               [(s.name, s.kind, s.status, s.created.replace("T", " "), c) for s, c in rows])
    hidden_note(len(subjects) - len(shown), "entries")
