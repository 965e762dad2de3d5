"""The report folder: the paper's Figures 10-12 with this study's numbers, figures beyond the
paper, report.md and report.html (figures embedded). Reads the store, never a cache.
"""

from __future__ import annotations

import functools
import multiprocessing
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.report.figures import DECOMPOSITION_FIGURE, DPI, FIGSIZE, FIGURES, draw_figure, figure_png
from delibctl.report.files import report_pages, write_pages
from delibctl.report.markdown import written_of
from delibctl.report.tables import (
    CLAIM_COLUMNS,
    DECOMPOSITION_COLUMNS,
    EXAMPLE_MIN_CYCLES,
    EXPERIMENT2_COLUMNS,
    claim_cells,
    decomposition_rows,
    example_pick,
    experiment2_rows,
)

if TYPE_CHECKING:
    from delibctl.config import Config, WorldConfig
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.deliberation.knowledge import Knowledge
    from delibctl.experiments.runs import RunPlan
    from delibctl.perception.layout import ClassLayout
    from delibctl.store.interface import ExperienceStore
    from delibctl.trial import TrialResult

# What drawing the figures imports (the report command loads them before it reads the store).
FIGURE_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.patches", "scipy.special")

# The figures are drawn in figures.py; their names, size and drawing are still read from here.
# The tables are tables.py's; they are still read from here too.
__all__ = ["CLAIM_COLUMNS", "DECOMPOSITION_COLUMNS", "DPI", "EXAMPLE_MIN_CYCLES", "EXPERIMENT2_COLUMNS", "FIGSIZE", "FIGURES",
           "FIGURE_MODULES", "build_report", "claim_cells", "decomposition_rows", "draw_figure", "example_pick",
           "experiment2_rows"]


def build_report(store: ExperienceStore, study: str, out: Path, workers: int | None = None,
                 executor: str = "local", scheduler: str | None = None,
                 summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write the report folder of a study or a group of replicates; ``workers`` processes draw
    the figures (default: the cores), on ``executor`` (make_executor's). A group's figures show
    its replicates pooled. ``summary``: the study's :func:`study_summary`, when the caller has
    just computed it from the same store (computing it again was a third of a report's work)."""
    from delibctl.experiments.executor import Pending, default_workers, make_executor
    from delibctl.experiments.study import exp2_name, find_group
    from delibctl.experiments.summary import study_summary
    from delibctl.report.study_md import study_markdown

    out.mkdir(parents=True, exist_ok=True)
    group = find_group(store, study)
    members = [study] if group is None else [m for m, _ in group.members if store.find_study(exp2_name(m, "coordinated"))]
    # Six independent figures of ~0.1 s each are most of a report's time, so they are drawn
    # in worker processes: the two that need no summary are handed out while this process
    # computes it, then the rest, slowest first so that the workers finish together. (Warming
    # the workers up while the store was read was tried: on two cores it only slowed the reads.)
    n = min(len(FIGURES), default_workers() if workers is None else workers)
    if workers is None and executor == "local" and "fork" not in multiprocessing.get_all_start_methods():
        n = 1  # a spawned worker imports matplotlib afresh (~1 s): more than it would save
    # A dask worker may be on another machine: it returns the PNG, which this process writes.
    remote = executor != "local"
    with make_executor(n, executor, scheduler) as pool:

        def draw(figure: tuple[str, Any]) -> Pending[Any]:
            return pool.submit(figure_png, None, figure) if remote else pool.submit(draw_figure, out, figure)

        choices = pooled_choices(store, [exp2_name(m, "coordinated") for m in members])
        example = members[0] if members else group.members[0].study  # type: ignore[union-attr]
        tasks = [draw(("choices_heatmap.png", choices)), draw(("example_trial.png", _example_trial(store, example)))]
        summary = dict(study_summary(store, study) if summary is None else summary)
        summary["written"] = written_of(store.find_study(study))
        extra = [DECOMPOSITION_FIGURE[0]] if summary.get("decomposition") else []  # only with its section
        tasks += [draw((name, summary)) for name in
                  ("tradeoff.png", "figure10_rms.png", "figure11_success.png", "figure12_reasoning_time.png", *extra)]
        # The pages while the workers draw (this process would only wait): only their writing,
        # with the figures embedded, is left for after the last figure.
        pages = report_pages(summary, study_markdown(summary), f"delibctl study {summary['study']}")
        drawn = {_written(out, task.result()) for task in tasks}
    assert drawn == {*FIGURES, *extra}, drawn
    write_pages(out, pages)
    return summary


def _written(out: Path, drawn: str | tuple[str, bytes]) -> str:
    """A figure task's name; a PNG it returned (from a dask worker) is written into ``out`` first."""
    if isinstance(drawn, str):
        return drawn
    name, png = drawn
    (out / name).write_bytes(png)
    return name


def pooled_choices(store: ExperienceStore, batches: list[str]) -> tuple[list[tuple[int, str, float, int]], ClassLayout]:
    """How often each (class, process, budget) acted, summed over the batches that exist, and
    the class layout they were classified under (the first batch's; a study's share one)."""
    from delibctl.experiments.batch import Batch
    from delibctl.perception import PAPER_LAYOUT
    from delibctl.perception.layout import layout_of

    total: dict[tuple[int, str, float], int] = {}
    layout = None
    for name in batches:
        info = store.find_study(name)
        if info is not None:
            if layout is None:
                try:
                    cfg = Batch.from_dict(name, info.config).cfg
                    layout = layout_of(cfg.perception, cfg.world)
                except ValueError:  # not a batch this version reads: the paper's layout names it
                    pass
            for c, d, t, k in store.choice_counts(name):
                total[(c, d, t)] = total.get((c, d, t), 0) + k
    return [(c, d, t, k) for (c, d, t), k in sorted(total.items())], layout or PAPER_LAYOUT


def _example_trial(store: ExperienceStore, study: str) -> Callable[[], tuple[WorldConfig, TrialResult, str]]:
    """The replay of the stored coordinated trial :func:`example_pick` picks, from its seed and
    the stored profiles, as a function of nothing: what it needs is read from the store here,
    and the trial is played (a whole one, recorded: a tenth of a second or more) by the worker
    that draws it, while this process computes the summary. The title names the trial as the
    store does (its run, as `delibctl runs show` takes it, and index)."""
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.study import exp1_name, exp2_name

    name = exp2_name(study, "coordinated")
    if store.find_study(name) is None:
        name = exp1_name(study)
    info = store.get_study(name)
    batch = Batch.from_dict(info.name, info.config)
    position = {batch.run_name(i): i for i in range(len(batch.plans))}
    runs = {r.id: position[r.name] for r in store.list_runs(study=info.name) if r.name in position}
    chosen = example_pick(store.trials_for_runs(list(runs))) if runs else None
    k, index = (0, 0) if chosen is None else (runs[chosen.run_id], chosen.trial_index)
    plan = batch.plans[k]
    digest = info.config.get("knowledge_digest")
    stored = store.load_knowledge(batch.cfg.knowledge.seed, digest=digest) if digest else None
    profiles = store.load_profiles(study)
    return functools.partial(replay_trial, batch.cfg, plan, index, stored, profiles, f"{batch.run_name(k)} · trial {index}")


def replay_trial(cfg: Config, plan: RunPlan, index: int, knowledge: Knowledge | None, profiles: ProfileTable,
                 title: str) -> tuple[WorldConfig, TrialResult, str]:
    """Trial ``index`` of ``plan`` played again, its trajectory recorded, with the selector the
    plan names reading ``profiles``: the example trial's figure data (world, result, title).
    ``knowledge`` None: acquired again (batches stored before knowledge was)."""
    from delibctl.deliberation import build_processes
    from delibctl.experiments.runs import make_selector
    from delibctl.trial import run_trial

    processes = build_processes(cfg, knowledge)
    selector = make_selector(plan, cfg, processes, profiles)
    result = run_trial(cfg, plan.seed_of(index), selector, processes, record_trajectory=True)
    return cfg.world, result, title
