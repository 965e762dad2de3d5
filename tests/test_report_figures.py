"""The report's figures read as figures: nothing clipped, legends naming every line and never
on the data, labels that do not overlap, class names instead of numbers, and a figure with
too little data that says so. Drawn from hand-made summaries (no store, no study run)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from figure_checks import (
    assert_disjoint,
    assert_legends_off_the_data,
    assert_nothing_clipped,
    box,
    extents,
    legend_labels,
    legends,
    text_box,
)
from matplotlib.text import Annotation, Text

from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.perception import CLASS_COUNT, FEATURES, PAPER_LAYOUT, class_label
from delibctl.report import labels
from delibctl.report.figures import FIGSIZE, FIGURES, POINT_AREA, make_figure
from delibctl.report.render import new_figure, trial_animation, trial_figure
from delibctl.trial import run_trial

# -- hand-made summaries ---------------------------------------------------------------------


def interval(mean: float, low: float, high: float) -> dict[str, float]:
    return {"mean": mean, "low": low, "high": high}


def selector(ms: tuple[float, float, float], pct: tuple[float, float, float], runs: int = 20) -> dict:
    return {"reasoning_ms_per_100": interval(*ms), "interceptions_pct": interval(*pct), "runs": runs}


# Experiment 2 as the full study measured it: four selectors within a few points and ms.
FULL = {
    "coordinated": selector((47185, 45272, 49098), (66.6, 64.5, 68.7)),
    "binary": selector((19500, 19000, 20000), (59.1, 57.0, 61.3)),
    "quantitative": selector((160100, 153000, 167000), (61.4, 59.3, 63.5)),
    "random": selector((59800, 58900, 60700), (67.4, 65.5, 69.2)),
    "qualitative": selector((58600, 57700, 59500), (70.0, 68.3, 71.7)),
    "oracle": selector((57800, 56900, 58700), (70.6, 68.6, 72.6)),
    "perfect": selector((0, 0, 0), (88.4, 86.9, 89.9)),
}
# And as a quick study does, over two runs: intervals across the whole axes, points in a heap.
QUICK = {
    "coordinated": selector((45300, 0, 252411), (70, 0, 100), 2),
    "binary": selector((19500, 0, 99549), (60, 0, 100), 2),
    "quantitative": selector((192000, 0, 1030610), (60, 0, 100), 2),
    "random": selector((54600, 0, 349384), (80, 0, 100), 2),
    "qualitative": selector((62400, 0, 306359), (80, 0, 100), 2),
    "oracle": selector((65100, 0, 310330), (70, 0, 100), 2),
    "perfect": selector((0, 0, 0), (90, 0, 100), 2),
}


def checkpoints(done: list[int]) -> list[dict]:
    rows = []
    for process, start, floor in (("binary", 1.4, 0.48), ("qualitative", 0.9, 0.5), ("quantitative", 0.9, 0.52)):
        for k, n in enumerate(done):
            rms = floor + (start - floor) / (1 + k)
            rows.append({"process": process, "budget_ms": 10.0, "trials_done": n, "rms": rms, "floor": floor,
                         "samples": 130})
    return rows


def summary(experiment2=FULL, experiment1=None, train_trials=180, early=(1, 3, 10), block=30) -> dict:
    return {
        "experiment1": checkpoints([1, 3, 10, 30, 60, 90, 120, 150, 180]) if experiment1 is None else experiment1,
        "experiment2": experiment2,
        "ceiling": {"reachable_pct": interval(94.7, 93.4, 96.0)},
        "config": {"experiment": {"train_trials": train_trials, "early_checkpoints": list(early),
                                  "block_trials": block}},
    }


def choices(classes, layout=PAPER_LAYOUT):
    """The heatmap's data: choice counts of the classes (and the layout naming them)."""
    return choice_counts(classes), layout


def choice_counts(classes) -> list[tuple[int, str, float, int]]:
    arms = [("binary", 10.0), ("qualitative", 20.0), ("qualitative", 30.0), ("qualitative", 40.0),
            ("quantitative", 40.0), ("quantitative", 70.0), ("quantitative", 100.0)]
    out = []
    for c in classes:
        d, t = arms[c % len(arms)]
        out.append((c, d, t, 1 + 37 * c))
        if c % 5 == 0:  # some classes share their cycles between two arms
            out.append((c, *arms[(c + 3) % len(arms)], 11))
    return sorted(out)


@pytest.fixture(scope="module")
def trial():
    cfg = DEFAULT
    processes = build_processes(cfg)
    result = run_trial(cfg, 3, FixedSelector("quantitative", 100.0), processes, record_trajectory=True)
    return cfg.world, result


def every_figure(trial, experiment2=FULL):
    """(name, data) for each figure of the report, on full-study-like data."""
    data = {"choices_heatmap.png": choices(range(0, CLASS_COUNT, 2)),
            "example_trial.png": (*trial, "paper-s1:exp2:coordinated/01-coordinated · trial 0")}
    return [(name, data.get(name, summary(experiment2))) for name in FIGURES]


# -- every figure ----------------------------------------------------------------------------


def test_no_figure_draws_anything_beyond_its_canvas_or_a_legend_on_its_data(trial):
    for name, data in every_figure(trial):
        fig = make_figure(name, data)
        assert_nothing_clipped(fig)
        assert_legends_off_the_data(fig)
    for name, data in every_figure(trial, QUICK):  # intervals across the axes, points in a heap
        if isinstance(data, dict):
            fig = make_figure(name, data)
            assert_nothing_clipped(fig)
            assert_legends_off_the_data(fig)


def test_laying_out_a_line_of_text_once_draws_every_figure_as_plain_agg_does(trial):
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from delibctl.report.agg import TextOnceCanvas, report_canvas

    if report_canvas() is not TextOnceCanvas:
        pytest.skip("plain Agg: this matplotlib is not the 3.10 whose draw_text TextOnceCanvas repeats")
    reused = {}
    for name, data in every_figure(trial):
        fig = make_figure(name, data)
        assert isinstance(fig.canvas, TextOnceCanvas), name
        fig.canvas.draw()
        ours, reused[name] = np.asarray(fig.canvas.buffer_rgba()).copy(), fig.canvas.get_renderer().reused
        FigureCanvasAgg(fig).draw()
        assert np.array_equal(ours, np.asarray(fig.canvas.buffer_rgba())), name
    # It did skip loading glyphs: for each of the heatmap's row labels and counts at least.
    assert reused["choices_heatmap.png"] >= 2 * len(range(0, CLASS_COUNT, 2)), reused


@pytest.mark.parametrize("ha, va", [("left", "center"), ("right", "center"), ("right", "bottom")])
def test_a_column_of_texts_draws_each_as_a_text_of_the_same_alignment_does(ha, va):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.font_manager import FontProperties
    from matplotlib.transforms import blended_transform_factory

    from delibctl.report.textcolumn import TextColumn

    texts = ["short   slow   no-wall", "far     fast   wall   ", "1,234", "gypsy jig", "medium  medium object"]
    drawn = []
    for one_artist in (True, False):
        fig, ax = new_figure((4, 3), (0.5, 0.1, 0.95, 0.9), 150)
        ax.set_ylim(-1, len(texts))
        beside = blended_transform_factory(ax.transAxes, ax.transData)
        if one_artist:
            ax.add_artist(TextColumn(texts, range(len(texts)), -0.02, beside, ha=ha, va=va,
                                     fontproperties=FontProperties(family="monospace", size=7)))
        else:
            for k, t in enumerate(texts):
                ax.text(-0.02, k, t, transform=beside, ha=ha, va=va, family="monospace", fontsize=7)
        FigureCanvasAgg(fig).draw()
        drawn.append(np.asarray(fig.canvas.buffer_rgba()).copy())
    assert np.array_equal(*drawn)  # the same pixels as a Text per line
    assert (drawn[0][..., 0] < 128).sum() > 500  # and there are glyphs in them


def test_a_line_drawn_again_comes_from_its_kept_bitmap_with_plain_aggs_pixels():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from delibctl.report.agg import TextOnceCanvas, report_canvas

    if report_canvas() is not TextOnceCanvas:
        pytest.skip("plain Agg: this matplotlib is not the 3.10 whose draw_text TextOnceCanvas repeats")

    def figure(words):
        fig, ax = new_figure((4, 3), (0.1, 0.1, 0.95, 0.9), 150)
        for k, w in enumerate(words):
            ax.text(0.1 + 0.2 * (k % 4), 0.1 + 0.2 * (k // 4), w, fontsize=8, rotation=30 * (k % 3))
        return fig

    words = ["wall", "no-wall", "wall", "object", "wall", "no-wall", "12", "12"]
    fig = figure(words)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert renderer.reused >= 4  # "wall" twice, "no-wall" and "12" once more: from their kept bitmaps
    # A line measured, then another canvas drawing in the same font (whose glyphs it replaces),
    # then the line drawn: drawn from its own glyphs, not the ones the font was left holding.
    prop = fig.axes[0].texts[0].get_fontproperties()
    renderer.get_text_width_height_descent("measured only", prop, False)
    FigureCanvasAgg(figure(list(reversed(words)))).draw()
    fig.axes[0].text(0.1, 0.9, "measured only", fontproperties=prop)
    fig.canvas.draw()
    ours = np.asarray(fig.canvas.buffer_rgba()).copy()
    FigureCanvasAgg(fig).draw()
    assert np.array_equal(ours, np.asarray(fig.canvas.buffer_rgba()))


def test_every_figure_saved_has_the_pixels_and_header_matplotlibs_own_png_has(trial):
    import io

    from PIL import Image

    from delibctl.report.canvas import DPI, png_data

    for name, data in every_figure(trial):
        theirs = io.BytesIO()
        fig = make_figure(name, data)
        dpi = fig.dpi
        ours = io.BytesIO(png_data(fig))
        assert fig.dpi == dpi, name  # the figure's own resolution kept, as savefig keeps it
        make_figure(name, data).savefig(theirs, format="png", dpi=DPI)
        with Image.open(ours) as a, Image.open(theirs) as b:
            assert (a.mode, a.size, a.info) == (b.mode, b.size, b.info), name
            assert np.array_equal(np.asarray(a), np.asarray(b)), name


def test_a_png_keeps_every_pixel_and_alpha_and_its_checksums_hold():
    import io

    from PIL import Image

    from delibctl.report.png import png_bytes

    rgba = np.random.default_rng(5).integers(0, 256, size=(37, 53, 4), dtype=np.uint8)  # alpha of every value
    data = png_bytes(rgba, 72, {"Title": "noise"})
    with Image.open(io.BytesIO(data)) as image:
        image.verify()  # every chunk's CRC
    with Image.open(io.BytesIO(data)) as image:
        assert (image.mode, image.size, image.info["Title"]) == ("RGBA", (53, 37), "noise")
        assert round(image.info["dpi"][0]) == 72
        assert np.array_equal(np.asarray(image), rgba)
    with pytest.raises(ValueError, match="height x width x 4"):
        png_bytes(rgba[..., :3], 72)


def test_figures_keep_the_reports_width_and_height_but_the_heatmap_grows(trial):
    for name, data in every_figure(trial):
        size = tuple(make_figure(name, data).get_size_inches())
        assert size[0] == FIGSIZE[0] and (size[1] == FIGSIZE[1] or name == "choices_heatmap.png" and size[1] > FIGSIZE[1])


def test_every_empty_figure_says_what_is_missing():
    empty = {
        "figure10_rms.png": (summary(experiment1=[], train_trials=2, early=(), block=6), "train for at least 6 trials"),
        "figure11_success.png": (summary(experiment2={}), "no selector evaluated yet"),
        "figure12_reasoning_time.png": (summary(experiment2={}), "no selector evaluated yet"),
        "tradeoff.png": (summary(experiment2={"random": selector((0, 0, 0), (0, 0, 0), runs=0)}),
                         "no selector evaluated yet"),
        "choices_heatmap.png": (([], PAPER_LAYOUT), "no coordinated cycle recorded yet"),
    }
    assert set(empty) == set(FIGURES) - {"example_trial.png"}  # a trial always has a picture
    for name, (data, why) in empty.items():
        fig = make_figure(name, data)
        said = [t.get_text() for t in fig.findobj(Text) if why in t.get_text()]
        assert said, name
        assert_nothing_clipped(fig)


def test_figure10_without_validation_trials_says_so_not_to_train_longer():
    fig = make_figure("figure10_rms.png", summary(experiment1=[]))
    assert any("validation trials are not recorded" in t.get_text() for t in fig.findobj(Text))


# -- Figure 10 -------------------------------------------------------------------------------


def floor_checkpoints(done: list[int], floors: tuple[float, float, float]) -> list[dict]:
    rows = checkpoints(done)
    for r in rows:
        r["floor"] = floors[("binary", "qualitative", "quantitative").index(r["process"])]
    return rows


@pytest.mark.parametrize("done", [[1, 3, 10, 30, 60, 90, 120, 150, 180], [1]], ids=["full", "one checkpoint"])
@pytest.mark.parametrize("floors", [(0.48, 0.5, 0.52), (0.2812, 0.2350, 0.2350)], ids=["apart", "two coincide"])
def test_figure10_names_each_floor_at_its_end_apart_from_the_others_in_its_process_colour(done, floors):
    fig = make_figure("figure10_rms.png", summary(experiment1=floor_checkpoints(done, floors)))
    renderer = extents(fig)
    ax = fig.axes[0]
    (legend,) = legends(fig)
    assert legend_labels(legend) == ["binary", "qualitative", "quantitative", "its floor (dashed)"]
    assert all(t.get_fontsize() >= 9 for t in legend.get_texts())
    by_label = {line.get_label(): line for line in ax.lines}
    names = {t.get_text(): t for t in ax.texts if t.get_gid() == "floor-label"}
    assert len(names) == 3
    for process, floor in zip(("binary", "qualitative", "quantitative"), floors):
        rms, dashed = by_label[process], by_label[f"{process}: floor"]
        assert dashed.get_linestyle() == "--" and dashed.get_color() == rms.get_color()
        assert dashed.get_marker() not in (None, "", "None")  # one checkpoint's floor is seen too
        (name,) = [t for text, t in names.items() if text.startswith(f"{process} floor")]
        assert name.get_color() == rms.get_color() and f"{floor:.3f}" in name.get_text()
        assert text_box(name, renderer)[0] >= ax.bbox.x1  # right of the axes, at the lines' end
    assert_disjoint({k: text_box(t, renderer) for k, t in names.items()})  # even where the floors coincide
    assert not labels.overlaps(box(legend.get_window_extent(renderer)), box(ax.title.get_window_extent(renderer)))
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


# -- Figures 11 and 12 -----------------------------------------------------------------------


def bar_colours(ax) -> dict[str, tuple]:
    from matplotlib.colors import to_rgba

    ticks = [t.get_text() for t in ax.get_xticklabels()]
    bars = sorted((p for p in ax.patches if p.get_height() is not None), key=lambda p: p.get_x())
    return {t: to_rgba(b.get_facecolor()) for t, b in zip(ticks, bars)}


@pytest.mark.parametrize("name", ["figure11_success.png", "figure12_reasoning_time.png"])
def test_figures_11_and_12_colour_the_coordinator_apart_and_name_their_metric(name):
    fig = make_figure(name, summary())
    ax = fig.axes[0]
    colours = bar_colours(ax)
    assert set(colours) == set(FULL)
    assert all(colours["coordinated"] != c for n, c in colours.items() if n != "coordinated")
    title = ax.get_title()
    assert ("interceptions (% of trials)" if "11" in name else "reasoning ms per 100 trials") in title
    assert "95% interval over 20 runs" in title
    (legend,) = legends(fig)
    assert legend_labels(legend)[:2] == ["coordinator", "other selectors"]
    assert all(t.get_fontsize() >= 9 for t in legend.get_texts())
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


def test_figure11_ceiling_is_a_legend_entry_off_the_bars():
    fig = make_figure("figure11_success.png", summary())
    ax = fig.axes[0]
    (legend,) = legends(fig)
    named = [line.get_label() for line in ax.lines if not line.get_label().startswith("_")]
    assert named == ["reachability ceiling (95%)"] and legend_labels(legend)[-1] == named[0]
    assert_legends_off_the_data(fig)


def test_figure12_shows_perfects_zero_as_a_mark_and_its_value():
    fig = make_figure("figure12_reasoning_time.png", summary())
    ax = fig.axes[0]
    marks = [line for line in ax.lines if line.get_gid() == "low-bar"]
    values = [t for t in ax.texts if t.get_gid() == "low-bar-value"]
    assert len(marks) == len(values) == 1  # perfect's 0 ms, and no other bar
    perfect = list(FULL).index("perfect")
    assert marks[0].get_xdata()[0] == pytest.approx(perfect) and values[0].get_text() == "0"
    assert marks[0].get_color() == "tab:grey"


# -- the trade-off ---------------------------------------------------------------------------


@pytest.mark.parametrize("experiment2", [FULL, QUICK], ids=["full", "quick"])
def test_tradeoff_names_each_point_clear_of_every_other_name_and_point(experiment2):
    fig = make_figure("tradeoff.png", summary(experiment2))
    renderer = extents(fig)
    ax = fig.axes[0]
    names = {a.get_text(): text_box(a, renderer) for a in ax.texts if isinstance(a, Annotation)}
    assert set(names) == set(experiment2)
    assert_disjoint(names)
    radius = math.sqrt(POINT_AREA) / 2 * fig.dpi / 72
    for sel, s in experiment2.items():
        px, py = ax.transData.transform((s["reasoning_ms_per_100"]["mean"], s["interceptions_pct"]["mean"]))
        point = (px - radius, py - radius, px + radius, py + radius)
        assert all(not labels.overlaps(point, b) for b in names.values()), f"a name covers {sel}'s point"
        assert labels.inside(names[sel], box(ax.bbox)), sel
    assert_nothing_clipped(fig)


def test_tradeoff_grows_its_axes_for_a_name_at_the_edge():
    crowded = {f"s{k}": selector((100000, 100000, 100000), (50, 50, 50)) for k in range(3)}
    crowded["edge"] = selector((200000, 200000, 200000), (100, 100, 100))
    fig = make_figure("tradeoff.png", summary(crowded))
    renderer = extents(fig)
    ax = fig.axes[0]
    assert ax.get_ylim()[1] <= 100 and ax.get_xlim()[0] >= 0  # what can be, still
    names = {a.get_text(): text_box(a, renderer) for a in ax.texts if isinstance(a, Annotation)}
    assert set(names) == set(crowded)
    assert_disjoint(names)
    assert all(labels.inside(b, box(ax.bbox)) for b in names.values())


# -- the decomposition's waterfall ------------------------------------------------------------


def decomposition(levels: list[float], half_width: float, runs: int = 100) -> dict:
    """A summary with a decomposition of these five levels (quantitative ... perfect)."""
    from delibctl.experiments.decomposition import REST, STEPS

    steps = []
    for i, (step, level) in enumerate(zip(STEPS, levels)):
        inc = None
        if i:
            d = level - levels[i - 1]
            inc = {"label": REST if step.own else step.label, "p": 0.01,
                   "points": interval(d, max(d - half_width, -100), min(d + half_width, 100))}
        steps.append({"key": step.key, "label": step.label, "own": step.own, "change": None, "settings": None,
                      "selector": step.selector, "increment": inc,
                      "interceptions_pct": interval(level, max(level - half_width, 0), min(level + half_width, 100))})
    return {**summary(), "decomposition": {"runs": runs, "trials": 100 * runs, "steps": steps,
                                           "total": {"points": interval(levels[-1] - levels[0], 0, 0), "p": 0.0}}}


@pytest.mark.parametrize("levels, half_width, runs", [([62.0, 68.4, 71.0, 78.7, 87.7], 1.5, 100),
                                                      ([60.0, 70.0, 65.0, 80.0, 90.0], 100.0, 2)],
                         ids=["full", "quick, a step down"])
def test_the_waterfall_shows_each_step_as_a_bar_from_the_level_before(levels, half_width, runs):
    from delibctl.report.figures import DECOMPOSITION_FIGURE

    fig = make_figure(DECOMPOSITION_FIGURE[0], decomposition(levels, half_width, runs))
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)
    ax = fig.axes[0]
    bars = sorted(ax.patches, key=lambda b: b.get_x())
    assert len(bars) == 6  # quantitative, three steps, the rest, perfect
    assert bars[0].get_y() == 0 and bars[0].get_height() == pytest.approx(levels[0])
    assert bars[-1].get_y() == 0 and bars[-1].get_height() == pytest.approx(levels[-1])
    for bar, before, after in zip(bars[1:5], levels, levels[1:]):  # each floats from the level before
        assert (bar.get_y(), bar.get_y() + bar.get_height()) == pytest.approx((before, after))
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    assert ticks[4].startswith("the rest") and ticks[0].endswith(f"{levels[0]:.1f}%")
    assert ax.get_ylim() == (0.0, 100.0)


def test_the_waterfall_without_a_decomposition_says_how_to_make_one():
    from delibctl.report.figures import DECOMPOSITION_FIGURE

    fig = make_figure(DECOMPOSITION_FIGURE[0], {**summary(), "decomposition": None})
    assert any("delibctl decompose" in t.get_text() for t in fig.findobj(Text))
    assert_nothing_clipped(fig)


def _crosses_by_sides(a, b):
    """Two segments properly cross: each one's ends strictly on both sides of the other's line."""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    (p1, p2), (q1, q2) = a, b
    return side(q1, q2, p1) * side(q1, q2, p2) < 0 and side(p1, p2, q1) * side(p1, p2, q2) < 0


def _hits_by_edges(seg, box):
    """A segment meets a box's inside: an end strictly inside, or a proper crossing of an edge."""
    if any(box[0] < x < box[2] and box[1] < y < box[3] for x, y in seg):
        return True
    c = ((box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3]))
    return any(_crosses_by_sides(seg, (c[i], c[(i + 1) % 4])) for i in range(4))


# Small integer coordinates, so that ends touching, collinear and shared edges come up often.
_point = st.tuples(st.integers(0, 6), st.integers(0, 6))


@settings(max_examples=400, deadline=None)
@given(_point, _point, _point, _point)
def test_the_label_geometry_agrees_with_the_side_tests_it_shortcuts(p1, p2, q1, q2):
    """segments_cross and segment_hits_box skip far segments by their extents first; the answer
    must be the plain side tests' in every case, touching and collinear ones included."""
    assert labels.segments_cross((p1, p2), (q1, q2)) == _crosses_by_sides((p1, p2), (q1, q2))
    box = (min(q1[0], q2[0]), min(q1[1], q2[1]), max(q1[0], q2[0]), max(q1[1], q2[1]))
    assert labels.segment_hits_box((p1, p2), box) == _hits_by_edges((p1, p2), box)


def test_labels_are_placed_apart_inside_their_bounds_or_refused():
    anchors = [(50.0, 50.0)] * 4 + [(95.0, 50.0)]
    sizes = [(30.0, 10.0)] * 5
    hard = [(a[0] - 4, a[1] - 4, a[0] + 4, a[1] + 4) for a in anchors]
    boxes = labels.place_labels(anchors, sizes, (0, 0, 100, 100), hard)
    assert boxes is not None
    for i, b in enumerate(boxes):
        assert labels.inside(b, (0, 0, 100, 100))
        assert not any(labels.overlaps(b, h) for h in hard)
        assert not any(labels.overlaps(b, o) for o in boxes[i + 1:])
    assert labels.place_labels(anchors, [(90.0, 60.0)] * 5, (0, 0, 100, 100), hard) is None


def test_a_label_steps_off_an_error_bar_when_a_near_place_is_clear():
    bar = (0.0, 49.0, 100.0, 51.0)  # a horizontal bar through the point
    (b,) = labels.place_labels([(50.0, 50.0)], [(20.0, 8.0)], (0, 0, 100, 100), soft=[bar])
    assert not labels.overlaps(b, bar)


# -- the heatmap -----------------------------------------------------------------------------


@pytest.mark.parametrize("classes", [range(CLASS_COUNT), [0, 17, 71]], ids=["all 72", "three"])
def test_heatmap_rows_are_the_classes_met_named_by_their_features_and_legible(classes):
    fig = make_figure("choices_heatmap.png", choices(classes))
    renderer = extents(fig)
    ax = fig.axes[0]
    (rows,) = [a for a in ax.artists if a.get_gid() == "class"]  # one TextColumn: a line per row
    assert [t.split() for t in rows.texts] == [class_label(c).split("/") for c in classes]
    assert rows.get_fontsize() >= 7
    boxes = [b for _, b, _ in rows.layout(renderer)]
    # Each name beside its own row, level with it.
    for k, (_, y0, _, y1) in enumerate(boxes):
        row_lo, row_hi = sorted(ax.transData.transform([(0, k + 0.5), (0, k - 0.5)])[:, 1])
        assert row_lo <= (y0 + y1) / 2 <= row_hi and abs((y0 + y1) / 2 - (row_lo + row_hi) / 2) < 2
    (header,) = [t for t in ax.texts if t.get_gid() == "features"]
    assert header.get_text().split() == list(FEATURES)  # the columns are named
    widths = {round(b[2] - b[0]) for b in [*boxes, text_box(header, renderer)]}
    assert len(widths) == 1  # one width: the features line up in columns under their names
    (cycles,) = [a for a in ax.artists if a.get_gid() == "cycles"]
    assert cycles.texts == [f"{sum(n for c2, *_, n in choice_counts(classes) if c2 == c):,}" for c in classes]
    every = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    level = [t for t in every if t.get_rotation() == 0]  # a rotated text's box is not its glyphs'
    assert_disjoint({**{f"{k}: {t.get_text()}": text_box(t, renderer) for k, t in enumerate(level)},
                     **{f"{column.get_gid()} {k}: {s}": b for column in (rows, cycles)
                        for k, (s, b, _) in enumerate(column.layout(renderer))}})
    # The arms' slanted names: parallel lines further apart than a line of text is high.
    arms = [t for t in ax.get_xticklabels() if t.get_text()]
    if len(arms) > 1:
        angle = math.radians(arms[0].get_rotation())
        spacing = abs(ax.transData.transform((1, 0))[0] - ax.transData.transform((0, 0))[0])
        assert spacing * math.sin(angle) > 1.2 * arms[0].get_fontsize() * fig.dpi / 72
    assert_nothing_clipped(fig)


# -- one trial -------------------------------------------------------------------------------


def test_the_example_trial_is_titled_by_its_run_and_index_and_its_legend_names_everything(trial):
    title = "paper-s1:exp2:coordinated/01-coordinated · trial 0"
    fig = make_figure("example_trial.png", (*trial, title))
    ax = fig.axes[0]
    assert ax.get_title(loc="left").startswith(title + ": ")
    assert str(trial[1].seed) not in ax.get_title(loc="left")
    (legend,) = legends(fig)
    assert set(legend_labels(legend)) == {"goal area", "players", "kick", "ball (colour: time)", "goalie",
                                          "predictions (cycle end)"}
    width = legend.get_window_extent(extents(fig)).width
    assert width < 0.3 * fig.bbox.width  # compact: not 40% of the canvas
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


@pytest.mark.parametrize("figsize", [FIGSIZE, None], ids=["report", "simulate"])
def test_a_trial_shows_time_and_direction_and_its_axes_are_in_metres(trial, figsize):
    from matplotlib.collections import LineCollection

    world, result = trial
    fig = trial_figure(world, result) if figsize is None else trial_figure(world, result, figsize)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    (path,) = [c for c in ax.collections if isinstance(c, LineCollection) and c.get_gid() == "ball-path"]
    # Coloured by time: the pieces are the whole path in order, each step (a segment) in the
    # colour its own start time maps to, and the colours follow time.
    pieces = [p.vertices for p in path.get_paths()]
    ball = np.array([(r[1], r[2]) for r in result.trajectory])
    assert np.array_equal(np.concatenate([pieces[0], *[p[1:] for p in pieces[1:]]]), ball)
    steps = np.repeat(path.get_array(), [len(p) - 1 for p in pieces])
    cmap, norm = path.get_cmap(), path.norm
    times = np.array([r[0] for r in result.trajectory[:-1]])
    assert np.array_equal(cmap(norm(steps), bytes=True), cmap(norm(times), bytes=True))
    assert list(path.get_array()) == sorted(path.get_array()) and len(pieces) > 10
    (bar,) = [a for a in fig.axes if a is not ax]
    assert bar.get_ylabel() == "time since the kick (s)"
    assert bar.get_ylim() == pytest.approx((0.0, result.trajectory[-1][0]))
    arrows = [t for t in ax.texts if t.get_gid() == "ball-arrow"]
    assert len(arrows) >= int(result.trajectory[-1][0] / 0.5) - 1  # one each half second
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


def trial_row(run_id: int, index: int, outcome: str, cycles: int):
    from delibctl.store.records import TrialRow

    return TrialRow(run_id, index, 1000 + index, outcome, 1.0, 1000, 0, 10.0 * cycles, cycles, None, None, None)


def test_the_example_trial_is_the_first_intercepted_one_with_enough_cycles():
    from delibctl.report.build import EXAMPLE_MIN_CYCLES, example_pick

    rows = [trial_row(1, 0, "intercepted", 3), trial_row(1, 1, "goal", 30), trial_row(1, 2, "intercepted", 9),
            trial_row(2, 0, "intercepted", 20)]
    assert EXAMPLE_MIN_CYCLES >= 5
    chosen = example_pick(rows, min_cycles=8)
    assert (chosen.run_id, chosen.trial_index) == (1, 2) and chosen.cycles >= 8
    short = [trial_row(1, 0, "intercepted", 3), trial_row(1, 1, "intercepted", 5), trial_row(1, 2, "goal", 30)]
    assert example_pick(short, min_cycles=8).trial_index == 1  # else the longest intercepted
    assert example_pick([trial_row(1, 0, "goal", 4), trial_row(1, 1, "stopped", 7)]).trial_index == 1
    assert example_pick([]) is None


def test_a_simulated_trial_is_named_by_its_seed_and_keeps_its_legend_off_the_field(trial):
    fig = trial_figure(*trial)
    assert fig.axes[0].get_title(loc="left").startswith(f"trial seed {trial[1].seed}: ")
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


def test_each_animation_frame_shows_its_time_and_the_predictions_made_by_then(trial):
    world, result = trial
    fig, draw, frames = trial_animation(world, result)
    (legend,) = legends(fig)
    assert set(legend_labels(legend)) == {"goal area", "players", "ball", "ball's path", "goalie",
                                          "predictions (cycle end)"}
    shown = []
    step = max(1, frames // 6)
    for i in range(0, frames, step):
        *_, predicted, clock = draw(i)
        t = result.trajectory[i * round(1 / (25 * world.dt))][0]
        assert clock.get_text() == f"t = {t:.2f} s"
        made = sum(c.t + c.budget_ms / 1000 <= t + 1e-9 for c in result.cycles)
        assert len(predicted.get_xdata()) == made
        shown.append(made)
    assert shown == sorted(shown) and shown[-1] > 0
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


def test_render_gif_writes_one_frame_per_25th_of_a_second(trial, tmp_path):
    from PIL import Image

    from delibctl.report.render import render_gif

    world, result = trial
    short = dataclasses.replace(result, trajectory=result.trajectory[:400])  # 0.4 s: 10 frames
    render_gif(world, short, tmp_path / "t.gif")
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.n_frames == 10 and gif.size == (480, 600)
        first = gif.convert("RGB").tobytes()
        gif.seek(9)
        assert gif.convert("RGB").tobytes() != first  # the ball moved, the clock ticked


def test_heatmap_colours_are_discrete_bins_and_a_long_table_has_lines_between_its_groups():
    from matplotlib.colors import BoundaryNorm

    from delibctl.report.heatmap import SHARE_NAMES

    fig = make_figure("choices_heatmap.png", choices(range(CLASS_COUNT)))
    ax = fig.axes[0]
    (image,) = ax.images
    assert isinstance(image.norm, BoundaryNorm) and image.cmap.N == len(SHARE_NAMES)
    assert image.norm(0.0) != image.norm(0.1) and image.norm(1.0) != image.norm(0.9)  # 0 and 1 have their own
    bar = fig.axes[1]
    assert [t.get_text() for t in bar.get_xticklabels()] == list(SHARE_NAMES)
    firsts = [class_label(c).split("/")[0] for c in range(CLASS_COUNT)]
    changes = [k for k in range(1, CLASS_COUNT) if firsts[k] != firsts[k - 1]]
    lines = sorted(line.get_ydata()[0] for line in ax.lines if line.get_gid() == "group-line")
    assert lines == [k - 0.5 for k in changes]


@pytest.mark.parametrize("spacing, n", [(8.0, 3), (12.0, 4)])
def test_a_leader_line_crosses_no_other_name_and_no_other_line(spacing, n):
    anchors = [(80.0 + spacing * i, 50.0 + spacing * j) for i in range(n) for j in range(n)]
    hard = [(a[0] - 2, a[1] - 2, a[0] + 2, a[1] + 2) for a in anchors]
    boxes = labels.place_labels(anchors, [(24.0, 6.0)] * len(anchors), (0, 0, 200, 120), hard)
    assert boxes is not None
    leaders = {i: (a, labels.nearest_point(b, a)) for i, (a, b) in enumerate(zip(anchors, boxes))
               if math.dist(a, labels.nearest_point(b, a)) > 10}
    assert leaders  # the grid is too tight for every name to sit by its point
    for i, seg in leaders.items():
        assert not any(labels.segment_hits_box(seg, b) for j, b in enumerate(boxes) if j != i)
        assert not any(labels.segments_cross(seg, other) for j, other in leaders.items() if j != i)


def test_a_heap_too_close_for_names_beside_it_gets_them_in_a_column_in_its_order():
    anchors = [(20.0, 50.0 + k) for k in range(8)]
    sizes = [(40.0, 8.0)] * 8
    hard = [(a[0] - 3, a[1] - 3, a[0] + 3, a[1] + 3) for a in anchors]
    boxes = labels.column_labels(anchors, sizes, (0, 0, 200, 100), hard)
    assert boxes is not None
    assert_disjoint({str(k): b for k, b in enumerate(boxes)})
    assert all(b[0] > max(h[2] for h in hard) for b in boxes)
    tops = [b[3] for b in boxes]
    assert tops == sorted(tops)  # the highest point's name highest
    assert labels.column_labels(anchors, [(40.0, 20.0)] * 8, (0, 0, 200, 100), hard) is None  # no room


def comparison(subjects: dict[str, dict[str, tuple]]) -> dict:
    rows = [{"subject": name, "selector": sel, "interceptions_pct": interval(*pct), "reasoning_ms_per_100": interval(*ms)}
            for name, sels in subjects.items() for sel, (pct, ms) in sels.items()]
    return {"experiment2": rows, "subjects": [{"name": n} for n in subjects]}


def test_comparison_bars_centre_on_the_bars_that_exist_and_mark_the_coordinator():
    from matplotlib.colors import to_rgba

    from delibctl.report.figures import COORDINATOR
    from delibctl.report.subjects import comparison_bars_figure

    data = comparison({"a": {"coordinated": ((60, 55, 65), (4e4, 3e4, 5e4)), "quantitative": ((62, 57, 67), (1e5, 9e4, 1.1e5))},
                       "b": {"coordinated": ((64, 59, 69), (4e4, 3e4, 5e4)), "random": ((66, 60, 70), (6e4, 5e4, 7e4))}})
    fig = comparison_bars_figure(data, "interceptions_pct", "interceptions (% of trials)")
    ax = fig.axes[0]
    bars = [p for p in ax.patches]
    ticks = {t.get_text(): x for t, x in zip(ax.get_xticklabels(), ax.get_xticks())}
    by_tick: dict[str, list] = {}
    for b in bars:
        mid = b.get_x() + b.get_width() / 2
        tick = min(ticks, key=lambda t: abs(ticks[t] - mid))
        by_tick.setdefault(tick, []).append(b)
    assert {t: len(v) for t, v in by_tick.items()} == {"coordinated": 2, "quantitative": 1, "random": 1}
    for tick, group in by_tick.items():  # each group centred on its tick: no half-empty groups
        mids = [b.get_x() + b.get_width() / 2 for b in group]
        assert sum(mids) / len(mids) == pytest.approx(ticks[tick])
    for b in by_tick["coordinated"]:
        assert to_rgba(b.get_edgecolor()) == to_rgba(COORDINATOR)
    assert all(to_rgba(b.get_edgecolor()) != to_rgba(COORDINATOR) for t in ("quantitative", "random") for b in by_tick[t])
    assert all(to_rgba(b.get_facecolor()) != to_rgba(COORDINATOR) for b in bars)  # orange is the coordinator's alone
    (legend,) = legends(fig)
    assert legend_labels(legend) == ["a", "b"] and all(t.get_fontsize() >= 9 for t in legend.get_texts())
    renderer = extents(fig)
    assert legend.get_window_extent(renderer).y0 >= ax.bbox.y1 - 1  # above the axes, not beside them
    assert "interceptions (% of trials)" in ax.get_title()
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


@pytest.mark.parametrize("subjects", [1, 2, 6])
def test_a_comparisons_trade_off_takes_the_room_its_legend_leaves_and_keeps_everything_on_the_canvas(subjects):
    """The top margin is made for a title over several rows of legend; with fewer rows the axes
    grow into it (a band of white above the title was 14% of the figure), and with more, the
    axes come down: the title's top is within a few pixels of the canvas's either way."""
    from delibctl.report.subjects import comparison_tradeoff_figure

    data = comparison({f"subject-{k}": {"coordinated": ((60, 55, 65), (4e4, 3e4, 5e4)),
                                         "quantitative": ((62, 57, 67), (1e5, 9e4, 1.1e5))} for k in range(subjects)})
    fig = comparison_tradeoff_figure(data)
    (ax,) = fig.axes
    renderer = extents(fig)
    top = max(ax.title.get_window_extent(renderer).y1, *(lg.get_window_extent(renderer).y1 for lg in legends(fig)))
    assert fig.bbox.height - 12 <= top <= fig.bbox.height, (top, fig.bbox.height)
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)


def test_the_learning_curve_colours_a_process_styles_a_budget_and_bands_it():
    from delibctl.report.subjects import learning_curve_figure

    curve = [{"process": p, "budget_ms": b, "trials_done": n, "mean_error_m": 0.1 * (1 + k) / n ** 0.3,
              "samples": 40, "low_m": 0.05, "high_m": 0.3}
             for k, (p, b) in enumerate([("binary", 10.0), ("qualitative", 20.0), ("qualitative", 50.0),
                                         ("quantitative", 40.0), ("quantitative", 130.0)]) for n in (5, 10, 15)]
    fig = learning_curve_figure({"t": curve})
    ax = fig.axes[0]
    lines = {line.get_label(): line for line in ax.lines}
    assert lines["qualitative 20 ms"].get_color() == lines["qualitative 50 ms"].get_color()
    assert lines["qualitative 20 ms"].get_linestyle() != lines["qualitative 50 ms"].get_linestyle()
    assert len({lines[f"{p}"].get_color() for p in ("binary 10 ms", "qualitative 20 ms", "quantitative 40 ms")}) == 3
    bands = [c for c in ax.collections if c.get_gid() == "band"]
    assert len(bands) == 3  # one per process (its first budget)
    (legend,) = legends(fig)
    assert all(t.get_fontsize() >= 9 for t in legend.get_texts())
    assert_nothing_clipped(fig)
    assert_legends_off_the_data(fig)
