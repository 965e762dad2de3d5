"""The report folder: the paper's Figures 10-12 with this study's numbers, figures beyond the
paper, report.md and report.html (figures embedded). Reads the store, never a cache.
"""

from __future__ import annotations

import base64
import html
import json
import multiprocessing
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from delibctl.config import WorldConfig
    from delibctl.trial import TrialResult

# What drawing the figures imports (the report command loads them before it reads the store).
FIGURE_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.patches", "scipy.stats")

FIGSIZE = (6.4, 4.0)
DPI = 100  # every figure is FIGSIZE * DPI = 640 x 400 pixels

FIGURES = {
    "figure10_rms.png": "Figure 10: RMS between learnt Q and held-out error at each checkpoint (dashed: floor)",
    "figure11_success.png": "Figure 11: interception success with 95% CI",
    "figure12_reasoning_time.png": "Figure 12: modelled reasoning time per 100 trials with 95% CI",
    "tradeoff.png": "Beyond the paper: success versus reasoning time per selector",
    "choices_heatmap.png": "Beyond the paper: which arm the coordinator chose per problem class",
    "example_trial.png": "Beyond the paper: one coordinated trial",
}


# The axes' (left, bottom, right, top) in each figure: room for the labels each one has.
PLAIN = (0.12, 0.12, 0.97, 0.92)
ROTATED_TICKS = (0.15, 0.22, 0.97, 0.97)
HEATMAP = (0.2, 0.12, 1.0, 0.92)
TITLE_AND_LEGEND = (0.12, 0.12, 0.97, 0.85)  # a row of legend between the title and the axes


def _figure(margins: tuple[float, float, float, float]):  # type: ignore[no-untyped-def]
    from delibctl.report.render import new_figure

    return new_figure(FIGSIZE, margins)


def build_report(store: Any, study: str, out: Path, workers: int | None = None) -> dict[str, Any]:
    """Write the report folder; ``workers`` processes draw the figures (default: the cores)."""
    from delibctl.experiments.executor import default_workers, make_executor
    from delibctl.experiments.study import exp2_name, study_summary

    out.mkdir(parents=True, exist_ok=True)
    # Six independent figures of ~0.1 s each are most of a report's time, so they are drawn
    # in worker processes: the two that need no summary are handed out while this process
    # computes it, then the rest, slowest first so that the workers finish together. (Warming
    # the workers up while the store was read was tried: on two cores it only slowed the reads.)
    n = min(len(FIGURES), default_workers() if workers is None else workers)
    if workers is None and "fork" not in multiprocessing.get_all_start_methods():
        n = 1  # a spawned worker imports matplotlib afresh (~1 s): more than it would save
    with make_executor(n) as executor:
        coordinated = exp2_name(study, "coordinated")
        choices = store.choice_counts(coordinated) if store.find_study(coordinated) else []
        tasks = [executor.submit(draw_figure, out, ("choices_heatmap.png", choices)),
                 executor.submit(draw_figure, out, ("example_trial.png", _example_trial(store, study)))]
        summary = study_summary(store, study)
        tasks += [executor.submit(draw_figure, out, (name, summary)) for name in
                  ("tradeoff.png", "figure10_rms.png", "figure11_success.png", "figure12_reasoning_time.png")]
        drawn = {task.result() for task in tasks}
    assert drawn == set(FIGURES), drawn
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True, default=str), encoding="utf-8")
    md = _markdown(summary)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(_html(summary, out), encoding="utf-8")
    return summary


def draw_figure(out: Path, figure: tuple[str, Any]) -> str:
    """Draw one figure into ``out``: (a key of FIGURES, what it shows); returns its file name.

    What it shows: the study summary for Figures 10-12 and the trade-off, the choice counts
    for the heatmap, (world config, trial result) for the example trial.
    """
    name, data = figure
    path = out / name
    if name == "figure10_rms.png":
        _fig10(data, path)
    elif name == "figure11_success.png":
        _bars(data, "success_pct", "success (% intercepted)", path)
    elif name == "figure12_reasoning_time.png":
        _bars(data, "reasoning_ms_per_100", "modelled reasoning time per 100 trials (ms)", path)
    elif name == "tradeoff.png":
        _tradeoff(data, path)
    elif name == "choices_heatmap.png":
        _heatmap(data, path)
    elif name == "example_trial.png":
        from delibctl.report.render import render_png

        world, result = data
        render_png(world, result, path, FIGSIZE)  # the report's size; the field keeps its aspect
    else:
        raise ValueError(f"no figure named {name!r}")
    return name


def _save(fig, path: Path) -> None:  # type: ignore[no-untyped-def]
    fig.savefig(path, format="png", dpi=DPI)


def _fig10(summary: dict[str, Any], path: Path) -> None:  # type: ignore[no-untyped-def]
    import math

    from matplotlib.lines import Line2D

    fig, ax = _figure(TITLE_AND_LEGEND)
    per: dict[str, dict[int, list[tuple[float, float, int]]]] = {}
    for b in summary["experiment1"]:
        if b["samples"]:  # an arm with nothing scored has no RMS to pool
            at = per.setdefault(b["process"], {}).setdefault(b["trials_done"], [])
            at.append((b["rms"], b["floor"], b["samples"]))
    handles = []
    for proc, blocks in sorted(per.items()):
        xs = sorted(blocks)
        rms = [math.sqrt(sum(r * r * n for r, _, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        floor = [math.sqrt(sum(f * f * n for _, f, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        line = ax.plot(xs, rms, marker="o", label=proc)[0]
        ax.plot(xs, floor, ls="--", color=line.get_color(), alpha=0.6)
        handles.append(line)
    handles.append(Line2D([], [], ls="--", color="grey", label="floor (RMS about class means)"))
    # A log axis: the early checkpoints (1, 3, 10 trials), where Q is still moving, get as much
    # room as the blocks after them; ticks are the checkpoints themselves, thinned where close.
    checkpoints = sorted({x for blocks in per.values() for x in blocks})
    if checkpoints and checkpoints[0] > 0:
        ax.set_xscale("log")
        ticks = [checkpoints[-1]]  # the end of training keeps its label
        for x in reversed(checkpoints[:-1]):
            if math.log10(ticks[0] / x) >= 0.1:
                ticks.insert(0, x)
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.minorticks_off()
    ax.set_xlabel("training trials done (log scale)")
    ax.set_ylabel("RMS (m)")
    # Above the axes, not on them: any corner of the plot may hold a curve.
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(handles), fontsize=8,
              frameon=False, handlelength=2.5)
    ax.set_title("Experiment 1: learnt Q vs held-out error", pad=22)
    _save(fig, path)


def _bars(summary: dict[str, Any], key: str, label: str, path: Path) -> None:  # type: ignore[no-untyped-def]
    fig, ax = _figure(ROTATED_TICKS)
    names = list(summary["experiment2"])
    means = [summary["experiment2"][n][key]["mean"] for n in names]
    low = [m - summary["experiment2"][n][key]["low"] for n, m in zip(names, means)]
    high = [summary["experiment2"][n][key]["high"] - m for n, m in zip(names, means)]
    ax.bar(names, means, yerr=[low, high], capsize=4, color="tab:blue")
    ax.set_ylabel(label)
    ax.tick_params(axis="x", labelrotation=30)
    _save(fig, path)


def _tradeoff(summary: dict[str, Any], path: Path) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    fig, ax = _figure(PLAIN)
    names = list(summary["experiment2"])
    x = np.array([[s["reasoning_ms_per_100"][k] for k in ("mean", "low", "high")] for s in summary["experiment2"].values()])
    y = np.array([[s["success_pct"][k] for k in ("mean", "low", "high")] for s in summary["experiment2"].values()])
    colors = [f"C{i % 10}" for i in range(len(names))]
    # One errorbar call for every selector (its bars take a colour each), not one per selector:
    # a call builds half a dozen artists, and drawing them was half this figure's time.
    ax.errorbar(x[:, 0], y[:, 0], xerr=[x[:, 0] - x[:, 1], x[:, 2] - x[:, 0]],
                yerr=[y[:, 0] - y[:, 1], y[:, 2] - y[:, 0]], fmt="none", ecolor=colors, capsize=0)
    ax.scatter(x[:, 0], y[:, 0], c=colors, zorder=3)
    for name, xm, ym in zip(names, x[:, 0], y[:, 0]):
        ax.annotate(name, (xm, ym), textcoords="offset points", xytext=(5, 5), fontsize=8)
    # A short study's intervals reach past what can be (with 2 runs, t is 12.7): keep the axes
    # to reasoning time >= 0 and success in 0-100%.
    ax.set_xlim(left=max(ax.get_xlim()[0], 0.0))
    ax.set_ylim(max(ax.get_ylim()[0], 0.0), min(ax.get_ylim()[1], 100.0))
    ax.set_xlabel("modelled reasoning time per 100 trials (ms)")
    ax.set_ylabel("success (%)")
    ax.set_title("success vs reasoning time")
    _save(fig, path)


def _heatmap(choices: list[tuple[int, str, float, int]], path: Path) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    from delibctl.perception import CLASS_COUNT

    arms = sorted({(d, t) for _, d, t, _ in choices}, key=lambda a: (a[1], a[0])) or [("none", 0.0)]
    grid = np.zeros((len(arms), CLASS_COUNT))
    for c, d, t, n in choices:
        grid[arms.index((d, t)), c] += n
    totals = grid.sum(axis=0, keepdims=True)
    share = np.divide(grid, totals, out=np.zeros_like(grid), where=totals > 0)
    fig, ax = _figure(HEATMAP)
    im = ax.imshow(share, aspect="auto", cmap="viridis", vmin=0, vmax=1)
    ax.set_yticks(range(len(arms)), [f"{d} {t:g}ms" for d, t in arms], fontsize=7)
    ax.set_xlabel("problem class (0-71)")
    ax.set_title("coordinator's choice per class (share of cycles)")
    fig.colorbar(im, ax=ax)
    _save(fig, path)


def _example_trial(store: Any, study: str) -> tuple[WorldConfig, TrialResult]:
    """Replay the first stored coordinated trial from its seed and the stored profiles."""
    from delibctl.deliberation import build_processes
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import make_selector
    from delibctl.experiments.study import exp1_name, exp2_name
    from delibctl.trial import run_trial

    name = exp2_name(study, "coordinated")
    if store.find_study(name) is None:
        name = exp1_name(study)
    info = store.get_study(name)
    batch = Batch.from_dict(info.name, info.config)
    plan = batch.plans[0]
    digest = info.config.get("knowledge_digest")
    stored = store.load_knowledge(batch.cfg.knowledge.seed, digest=digest) if digest else None
    processes = build_processes(batch.cfg, stored)  # None: acquire it again (older batches)
    profiles = store.load_profiles(study)
    selector = make_selector(plan, batch.cfg, processes, profiles)
    return batch.cfg.world, run_trial(batch.cfg, plan.seed_of(0), selector, processes, record_trajectory=True)


def _markdown(summary: dict[str, Any]) -> str:
    lines = [f"# delibctl study `{summary['study']}`", "",
             f"delibctl {summary['version']}. This project's numbers, read from its experience store, beside the "
             "paper's (Ulam, section V).", "",
             "## Experiment 2 (Figures 11 and 12)", "",
             "| selector | success % (95% CI) | reasoning ms / 100 trials (95% CI) | goals conceded | physical-limit share of failures |",
             "|---|---|---|---|---|"]
    for name, s in summary["experiment2"].items():
        sp, rt = s["success_pct"], s["reasoning_ms_per_100"]
        share = s["physical_limit_share_of_failures"]
        lines.append(f"| {name} | {sp['mean']:.1f} ({sp['low']:.1f}-{sp['high']:.1f}) | {rt['mean']:,.0f} "
                     f"({rt['low']:,.0f}-{rt['high']:,.0f}) | {s['goals_conceded']} | "
                     f"{'-' if share != share else f'{100 * share:.0f}%'} |")
    lines += ["", "## The paper's claims", "", "| claim | paper | holds here | our evidence |", "|---|---|---|---|"]
    for c in summary["claims"]:
        lines.append(f"| {c['claim']} | {c.get('paper', '')} | {'yes' if c['holds'] else 'no'} | {c['evidence']} |")
    lines += ["", "Paper: coordinated 70% success, not significantly better than always-quantitative, with "
              "about half its reasoning time; RMS converging to between one and two; ~20% of failures "
              "due to the robot's physical limits.", "", "## Experiment 1 (Figure 10)", "",
              "After every block of training trials, the profile snapshot Q(C, d, t) is scored against the "
              "errors of held-out validation trials of the same process (every budget scored, never learnt "
              "from): RMS of (Q - e) over those samples. The floor is the RMS of the same errors about "
              "their class means, which no per-class estimate can beat; errors are in metres (the paper's "
              "unit is not stated).", "",
              "| process | budget ms | trials | RMS (m) | floor (m) | samples |", "|---|---|---|---|---|---|"]
    for b in summary["experiment1"]:
        lines.append(f"| {b['process']} | {b['budget_ms']:g} | {b['trials_done']} | {b['rms']:.4f} | {b['floor']:.4f} | {b['samples']} |")
    lines += ["", "## Why these numbers differ from the paper's", "",
              "- Success is lower than the paper's 70% for every selector because in this world even a goalie "
              "with perfect foresight intercepts only the share shown for `perfect`: many kicks stop or "
              "are deflected away, and fast direct shots outrun a 2 m/s goalie.",
              "- The impending-collision features look 0.5 s ahead, not one cycle: with one cycle the class "
              "only flags collisions that spoil the current 200 ms prediction, the coordinator picks binary "
              "up to a collision that changes the interception plan, and it lost to always-quantitative "
              "(see docs/decisions.md, where the measurements are).",
              "- The coordinator's tolerance is 0.02 m: looser tolerances admitted cheap arms whose 200 ms "
              "error is small but whose plans are worse.",
              "- The oracle is the virtual best by the paper's quality measure (least 200 ms error), not by "
              "success; a cheap arm exact for one cycle can plan worse, so the oracle is not a ceiling "
              "on success. `perfect` is.", ""]
    lines += ["## Figures", ""]
    for fname, caption in FIGURES.items():
        lines.append(f"![{caption}]({fname})")
        lines.append("")
    lines += ["## Config", "", "```json", json.dumps(summary["config"], indent=2, sort_keys=True), "```", ""]
    return "\n".join(lines)


def _html(summary: dict[str, Any], out: Path) -> str:
    md = _markdown(summary)
    body: list[str] = []
    in_table = False
    for line in md.splitlines():
        if line.startswith("|"):
            cells = [html.escape(c.strip()) for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-"):
                continue
            if not in_table:
                body.append("<table border=1 cellspacing=0 cellpadding=3>")
                in_table = True
            body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
            continue
        if in_table:
            body.append("</table>")
            in_table = False
        if line.startswith("!["):
            caption, fname = line[2:].split("](")
            data = base64.b64encode((out / fname.rstrip(")")).read_bytes()).decode()
            body.append(f"<figure><img src='data:image/png;base64,{data}'><figcaption>{html.escape(caption)}</figcaption></figure>")
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line.lstrip('# '))}</h{level}>")
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    return "<!doctype html><html><head><meta charset='utf-8'><title>delibctl report</title></head><body>" + "\n".join(body) + "</body></html>"
