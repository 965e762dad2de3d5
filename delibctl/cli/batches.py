"""Running a list of batches from a command: one progress bar, one interrupt message."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from delibctl.cli.output import Progress

if TYPE_CHECKING:
    from delibctl.experiments.batch import Batch
    from delibctl.store.interface import ExperienceStore


def run_batches(store: ExperienceStore, batches: Sequence[Batch], executor: Any, label: str, again: str,
                on_interrupt: Any, *, quiet: bool, what: str = "") -> None:
    """Run (or finish) ``batches`` in order under one progress bar labelled ``label``; an
    interrupt says how many of their trials are saved and ``again``, the command that finishes
    them (``what`` names them in that line)."""
    from delibctl.experiments.batch import run_batch, trials_saved

    def said() -> str:
        counts = [trials_saved(store, b) for b in batches]
        return (f"interrupted: {sum(s for s, _ in counts)} of {sum(p for _, p in counts)} trials{what} are saved; "
                f"finish with: {again}")

    on_interrupt.say = said
    counts = [trials_saved(store, b) for b in batches]
    if not batches:
        return
    with Progress(max(sum(p for _, p in counts), 1), label, quiet=quiet, done=sum(s for s, _ in counts)) as bar:
        for batch in batches:
            run_batch(store, batch, executor, resume=store.find_study(batch.name) is not None,
                      on_trial=lambda r: bar.advance(r.intercepted))
