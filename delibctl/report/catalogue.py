"""Each study kind's figures as a catalogue: a figure's file name, its caption and how it is
drawn from (the summary, the store), for any reader that draws them itself (the web view draws
them into memory). A kind declares its own with ``figures = "module:function"``
(kinds.base.StudyKind.figures); a kind that declares none shows its tables only."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from delibctl.store.interface import ExperienceStore

# A figure: its caption, and how it is drawn from (the summary, the store).
Draw = Callable[[dict[str, Any], "ExperienceStore"], "Figure"]
Figures = dict[str, tuple[str, Draw]]


def drawn_by(function: Callable[..., Figure], *args: Any) -> Draw:
    """A Draw calling ``function(summary, *args)`` (the store unused)."""

    def draw(summary: dict[str, Any], _store: ExperienceStore) -> Figure:
        return function(summary, *args)

    return draw


def study_figures(summary: dict[str, Any]) -> Figures:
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


def evaluate_figures(summary: dict[str, Any]) -> Figures:
    from delibctl.report.build import pooled_choices
    from delibctl.report.figures import make_figure
    from delibctl.report.subjects import runs_figure

    out: Figures = {"runs.png": (f"interceptions per run of {summary['selector']}", lambda s, _store: runs_figure(s))}
    if summary["selector"] == "coordinated":
        out["choices_heatmap.png"] = ("which arm the coordinator chose per problem class", lambda s, store: make_figure(
            "choices_heatmap.png", pooled_choices(store, [s["study"]])))
    return out


def train_figures(summary: dict[str, Any]) -> Figures:
    from delibctl.report.subjects import learning_curve_figure

    return {"learning_curve.png": ("each arm's mean prediction error through training",
                                   lambda s, _store: learning_curve_figure({s["study"]: s["learning_curve"]}))}


def sweep_figures(summary: dict[str, Any]) -> Figures:
    from delibctl.report.sweep import MEASURES, key_figure

    return {f"{short}_vs_{key.replace('.', '_')}.png": (
        f"{label} against {key}, 95% CI over runs", drawn_by(key_figure, key, measure, label))
        for key, _ in summary["grid"] for measure, label, short in MEASURES}


def sensitivity_figures(summary: dict[str, Any]) -> Figures:
    from delibctl.report.sensitivity import AXIS_LABELS, axis_figure

    return {f"sensitivity_{axis}.png": (f"interceptions and reasoning time against {AXIS_LABELS[axis]}, 95% CI over runs",
                                        drawn_by(axis_figure, axis)) for axis in summary["axes"]}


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
