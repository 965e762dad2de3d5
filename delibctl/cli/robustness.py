"""``delibctl robustness``: re-run a study under each variant and say which claims still hold."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Optional

import typer

from delibctl.cli.checks import check_counts, check_workers
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import Progress, print_json
from delibctl.cli.store_access import command_line, open_store
from delibctl.parsing import unknown

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


def _bar(total: int, saved: int, *, name: str, quiet: bool) -> Progress:
    """A variant's progress bar, counting on from its ``saved`` trials."""
    return Progress(total, name, quiet=quiet, done=saved)


def robustness(
    ctx: typer.Context,
    study: Optional[str] = typer.Option(None, "--study", help="Study or group of replicates (default: the most recent)."),
    variant: Optional[list[str]] = typer.Option(None, "--variant", help="Variant to run (repeatable; default: all of them)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Evaluation runs per replicate of each variant (default: the study's)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print the table as JSON."),
) -> None:
    """Run the study again under each variant (time model, evaluation measure, tolerance x0.5 and
    x2, lookahead x0.5 and x2), as studies named STUDY~VARIANT with the same seeds, and print
    which claims hold under each. Variants already recorded are not run again; an interrupted
    one is finished. `delibctl report` shows the table too."""
    from delibctl.experiments import robustness as rb

    keys = [v.key for v in rb.VARIANTS]
    for key in variant or ():
        if key not in keys:
            fail(f"--variant: {unknown('variant', key, keys)}")
    check_counts(("--runs", runs))
    check_workers(workers)
    reuse = _reuse_setting(rb.REUSE_ENV)
    with user_errors() as on_interrupt:
        from delibctl.experiments import study as st
        from delibctl.experiments.summary import study_summary
        from delibctl.experiments.executor import make_executor

        with open_store(ctx, write=False):  # a missing store is an error, not a new empty one
            pass
        with open_store(ctx, write=True) as store:
            if study is None:
                study = st.latest(store)
                if study is None:
                    raise ValueError("no study in this store: run `delibctl reproduce` first")
            cfg = st.stored_config(store, study)
            if cfg is None:
                raise st.no_study(store, study, " in this store")
            chosen = [v for v in rb.VARIANTS if not variant or v.key in variant]
            saved, planned = st.trials_saved(store, study, cfg)
            on_interrupt.say = _interrupted(ctx, store, study, cfg, chosen, variant, runs)
            with make_executor(workers) as executor:
                for v in chosen:
                    name = rb.variant_name(study, v)
                    if rb.completed(store, name):
                        continue
                    started = st.stored_config(store, name)  # an interrupted variant: finish it as started
                    st.run_study(store, name, started or rb.variant_config(cfg, v, runs), executor,
                                 st.find_group(store, name), resume=started is not None,
                                 progress=functools.partial(_bar, name=name, quiet=as_json),
                                 parent=study, record={"variant": v.key},
                                 reuse=rb.reuse_of(study, v) if reuse else None)
            rb.settle_base(store, study, base_complete=saved == planned)
            summary = study_summary(store, study)
    table = summary["robustness"]
    if as_json:
        print_json(table)
        return
    from delibctl.cli.tables import show_table

    show_table(f"robustness of {study}'s claims", ("claim", *table["columns"]),
               [(row["claim"], *row["verdicts"]) for row in table["rows"]])


def _interrupted(ctx: typer.Context, store: ExperienceStore, study: str, cfg: Any, chosen: list[Any],
                 variant: Optional[list[str]], runs: Optional[int]) -> Callable[[], str]:
    """The line of a ``robustness`` a signal stopped: the variants' trials saved, how to finish them."""
    from delibctl.experiments import robustness as rb
    from delibctl.experiments import study as st

    def interrupted() -> str:
        counts = [st.trials_saved(store, rb.variant_name(study, v),
                                  st.stored_config(store, rb.variant_name(study, v)) or rb.variant_config(cfg, v, runs))
                  for v in chosen]
        again = ["robustness", "--study", study, *(a for v in variant or () for a in ("--variant", v)),
                 *(("--runs", str(runs)) if runs is not None else ())]
        return (f"interrupted: {sum(c[0] for c in counts)} of {sum(c[1] for c in counts)} trials of the variants "
                f"of study {study!r} are saved; resume with: {command_line(ctx, *again)}")

    return interrupted


def _reuse_setting(name: str) -> bool:
    """$DELIBCTL_REUSE: 1 (the default) copies the runs a variant cannot change, 0 simulates them."""
    value = os.environ.get(name, "1").strip()
    if value not in ("0", "1"):
        fail(f"{name}: expected 0 or 1, got {value!r}")
    return value == "1"


def register(app: typer.Typer) -> None:
    app.command()(robustness)
