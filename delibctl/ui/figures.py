"""The figures and tables a page shows of a row or of a comparison, as `delibctl report` draws
them (the report's own drawing functions), rendered to PNG bytes in memory: nothing is written.

A summary is computed from the store once and kept while the runs below the row are unchanged
(their trial counts and statuses), so a page and its figures, and a page polled while nothing
runs, read the store once.
"""

from __future__ import annotations

import io
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from delibctl.store.interface import ExperienceStore

# A figure: its caption, and how it is drawn from (the summary, the store).
Draw = Callable[[dict[str, Any], "ExperienceStore"], "Figure"]
Figures = dict[str, tuple[str, Draw]]

_LOCK = threading.Lock()  # matplotlib is not thread-safe; requests are served from a thread pool
_CACHE: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
CACHE_SIZE = 16


def _state(store: ExperienceStore, names: Sequence[str]) -> tuple[Any, ...]:
    runs = [r for n in names for r in store.list_runs(study=n, parts=True)]
    return tuple((r.id, r.trials_done, r.status) for r in runs)


def cached(store: ExperienceStore, key: tuple[str, ...], compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``compute()``, or what it gave last for ``key`` while the runs below are as they were."""
    full = (key, _state(store, key[1:]))
    with _LOCK:
        if full in _CACHE:
            _CACHE.move_to_end(full)
            return _CACHE[full]
    value = compute()
    with _LOCK:
        _CACHE[full] = value
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def summary_of(store: ExperienceStore, name: str) -> dict[str, Any]:
    """The report's summary of the reportable row ``name`` (its kind's), ValueError if it is none."""
    from delibctl.experiments import subjects as sj

    subject = sj.resolve(store, name)
    return cached(store, ("summary", name), lambda: sj.summary(store, subject))


def comparison_of(store: ExperienceStore, names: Sequence[str]) -> dict[str, Any]:
    """What `report --study A --study B` compares (experiments/subjects.py's compare)."""
    from delibctl.experiments import subjects as sj

    chosen = [sj.resolve(store, n) for n in names]
    return cached(store, ("compare", *names), lambda: sj.compare(store, chosen))


# --------------------------------------------------------------------------- each kind's figures

def drawn_by(function: Callable[..., Figure], *args: Any) -> Draw:
    """A Draw calling ``function(summary, *args)`` (the store unused)."""

    def draw(summary: dict[str, Any], _store: ExperienceStore) -> Figure:
        return function(summary, *args)

    return draw


def _study(summary: dict[str, Any]) -> Figures:
    from delibctl.experiments.study import exp2_name
    from delibctl.report.build import pooled_choices
    from delibctl.report.figures import DECOMPOSITION_FIGURE, FIGURES, make_figure

    members = [m["study"] for m in summary["group"]["members"]] if "group" in summary else [summary["study"]]
    out: Figures = {name: (FIGURES[name], drawn_by(lambda s, n: make_figure(n, s), name))
                    for name in ("figure11_success.png", "figure12_reasoning_time.png", "tradeoff.png",
                                 "figure10_rms.png")}
    out["choices_heatmap.png"] = (FIGURES["choices_heatmap.png"], lambda _s, store: make_figure(
        "choices_heatmap.png", pooled_choices(store, [exp2_name(m, "coordinated") for m in members])))
    if summary.get("decomposition"):
        name, caption = DECOMPOSITION_FIGURE
        out[name] = (caption, lambda s, _store: make_figure(name, s["decomposition"]))
    return out


def _evaluate(summary: dict[str, Any]) -> Figures:
    from delibctl.report.build import pooled_choices
    from delibctl.report.figures import make_figure
    from delibctl.report.subjects import runs_figure

    out: Figures = {"runs.png": (f"interceptions per run of {summary['selector']}", lambda s, _store: runs_figure(s))}
    if summary["selector"] == "coordinated":
        out["choices_heatmap.png"] = ("which arm the coordinator chose per problem class", lambda s, store: make_figure(
            "choices_heatmap.png", pooled_choices(store, [s["study"]])))
    return out


def _train(summary: dict[str, Any]) -> Figures:
    from delibctl.report.subjects import learning_curve_figure

    return {"learning_curve.png": ("each arm's mean prediction error through training",
                                   lambda s, _store: learning_curve_figure({s["study"]: s["learning_curve"]}))}


def _sweep(summary: dict[str, Any]) -> Figures:
    from delibctl.report.sweep import MEASURES, key_figure

    return {f"{short}_vs_{key.replace('.', '_')}.png": (
        f"{label} against {key}, 95% CI over runs", drawn_by(key_figure, key, measure, label))
        for key, _ in summary["grid"] for measure, label, short in MEASURES}


def _sensitivity(summary: dict[str, Any]) -> Figures:
    from delibctl.report.sensitivity import AXIS_LABELS, axis_figure

    return {f"sensitivity_{axis}.png": (f"interceptions and reasoning time against {AXIS_LABELS[axis]}, 95% CI over runs",
                                        drawn_by(axis_figure, axis)) for axis in summary["axes"]}


# A kind's figures, as its report draws them; a kind not named here (seeds, a plugin's) shows its tables.
BY_KIND: dict[str, Callable[[dict[str, Any]], Figures]] = {
    "study": _study, "group": _study, "evaluate": _evaluate, "train": _train, "sweep": _sweep,
    "sensitivity": _sensitivity,
}


def figures_of(summary: dict[str, Any]) -> Figures:
    kind = BY_KIND.get(summary["kind"])
    return {} if kind is None else kind(summary)


def comparison_figures(comparison: dict[str, Any]) -> Figures:
    from delibctl.report.subjects import (
        comparison_bars_figure,
        comparison_rms_figure,
        comparison_tradeoff_figure,
        learning_curve_figure,
    )

    out: Figures = {
        "comparison_interceptions.png": ("interceptions per selector, subjects side by side (95% CI)",
                                         lambda c, _store: comparison_bars_figure(c, "interceptions_pct",
                                                                                  "interceptions (% of trials)")),
        "comparison_reasoning_time.png": ("modelled reasoning time per 100 trials, subjects side by side (95% CI)",
                                          lambda c, _store: comparison_bars_figure(c, "reasoning_ms_per_100",
                                                                                   "reasoning ms / 100 trials")),
        "comparison_tradeoff.png": ("interceptions vs reasoning time, every subject's selectors",
                                    lambda c, _store: comparison_tradeoff_figure(c)),
    }
    if comparison["experiment1"]:
        out["comparison_rms.png"] = ("experiment 1 (Figure 10) of the studies, overlaid",
                                     lambda c, _store: comparison_rms_figure(c))
    if comparison["learning_curves"]:
        out["learning_curve.png"] = ("the train batches' learning curves, overlaid",
                                     lambda c, _store: learning_curve_figure(c["learning_curves"]))
    return out


def png(draw: Callable[[], Figure]) -> bytes:
    """The figure ``draw()`` makes, as PNG bytes at the report's resolution."""
    from delibctl.report.figures import DPI

    buffer = io.BytesIO()
    with _LOCK:
        draw().savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()
