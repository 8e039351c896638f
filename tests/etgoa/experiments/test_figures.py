"""The experiments' figures: 95 % intervals computed right, legends and counts clear of the data,
goal labels on top, and an SVG beside every PNG."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from etgoa.experiments import figures
from etgoa.experiments.maps import ExampleMap, Phase

ENVS = {env: {s: {"deliveries": k, "episodes": 20} for s, k in zip(("random", "goa", "etgoa", "periodic"), ks)}
        for env, ks in (("static", (10, 18, 18, 18)), ("dynamic", (12, 12, 18, 20)))}
TABLE = [{"predicted": p, "observed": o, "n": n} for p, o, n in
         ((0.05, 0.0, 2), (0.15, 0.0, 0), (0.25, 0.0, 2), (0.35, 0.0, 2), (0.55, 0.5, 2), (0.65, 1.0, 3),
          (0.75, 1.0, 5), (0.85, 0.89, 9), (0.98, 1.0, 175))]


def extents(fig, artists):
    r = fig.canvas.get_renderer()
    return [a.get_window_extent(r) for a in artists if a.get_visible() and a.get_window_extent(r).width > 0]


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_mean_ci_is_the_student_t_interval_from_the_population_sd():
    rng = np.random.default_rng(3)
    for n in (2, 5, 22, 100):
        x = rng.uniform(0, 1, n)
        lo, hi = figures.mean_ci(x.mean(), x.std(ddof=0), n)
        want = stats.t.interval(0.95, n - 1, loc=x.mean(), scale=stats.sem(x))
        assert lo == pytest.approx(want[0]) and hi == pytest.approx(want[1])
    lo, hi = figures.mean_ci([0.5], [0.1], [1])
    assert np.isnan(lo[0]) and np.isnan(hi[0])  # one episode: no interval, not a zero-width one


def test_wilson_interval_of_a_known_case():
    lo, hi = figures.wilson(18, 20)
    assert (round(lo, 3), round(hi, 3)) == (0.699, 0.972)


def test_the_deliveries_legend_covers_no_bar_interval_or_count():
    fig = figures.deliveries_figure(ENVS)
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = extents(fig, [ax.get_legend()])[0]
    data = extents(fig, ax.patches) + extents(fig, ax.texts) + extents(fig, ax.lines) + extents(fig, ax.collections)
    assert data and not any(overlaps(legend, d) for d in data)


def test_reliability_counts_collide_with_no_tick_label_nor_each_other():
    fig = figures.reliability_figure(TABLE, 0.027, "GOA, static, t = 0")
    fig.canvas.draw()
    ax, axn = fig.axes
    counts = extents(fig, axn.texts)
    ticks = extents(fig, ax.get_xticklabels() + ax.get_yticklabels() + axn.get_xticklabels()
                    + axn.get_yticklabels())
    assert len(counts) == sum(1 for r in TABLE if r["n"])
    assert not any(overlaps(c, t) for c in counts for t in ticks)
    assert not any(overlaps(a, b) for i, a in enumerate(counts) for b in counts[i + 1:])


def example():
    hz = np.array([[38.0, 45.0, 2.0, 0], [40.0, 47.0, 2.0, 0], [36.0, 47.0, 2.0, 1]])
    path = np.array([[10, 10], [11, 10], [12, 11]])
    return ExampleMap("m", 0, "etgoa", (10, 10), [("A1", 45, 20), ("A3", 38, 47)], 2.0, 10.0, (50, 50), True,
                      [Phase("t = 0", hz, path, (10, 10))])


def test_the_map_has_axes_a_legend_and_goal_labels_above_the_hazards(tmp_path):
    figures.example_maps([example()], tmp_path / "map.png")
    fig = figures.new_figure(4, 4)
    ax = fig.add_subplot()
    figures._draw_map(ax, example(), example().phases[0])
    labels = [t for t in ax.texts if t.get_text() in ("A1", "A3")]
    assert len(labels) == 2 and ax.get_xlabel().startswith("x (cells")
    top_patch = max(p.get_zorder() for p in ax.patches)
    assert all(t.get_zorder() > top_patch and t.get_path_effects() for t in labels)
    names = {h.get_label() for h in figures.map_legend_handles()}
    assert {"crater", "dust zone", "goal (reach radius)", "start"} <= names


def test_every_figure_is_written_as_png_and_svg(tmp_path):
    trace = {"mean": [0.9, 0.8, 0.5], "std": [0.1, 0.1, 0.2], "n": [20, 20, 16]}
    made = [figures.deliveries(ENVS, tmp_path / "deliveries.png"),
            figures.confidence({"easy_hard_easy": trace, "hard_easy_hard": trace}, [1], tmp_path / "confidence.png"),
            figures.example_maps([example()], tmp_path / "map.png"),
            figures.reliability(TABLE, 0.03, "t", tmp_path / "reliability.png")]
    for p in made:
        assert p.suffix == ".png" and p.read_bytes()[:4] == b"\x89PNG"
        assert "<svg" in p.with_suffix(".svg").read_text()


def test_the_reliability_legend_covers_no_point_interval_or_diagonal():
    # an overconfident model puts points in the lower right, where the legend used to be
    over = TABLE + [{"predicted": 0.92, "observed": 0.1, "n": 40}]
    fig = figures.reliability_figure(over, 0.2, "overconfident")
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = extents(fig, [ax.get_legend()])[0]
    data = extents(fig, ax.lines) + extents(fig, ax.collections) + [ax.get_window_extent(fig.canvas.get_renderer())]
    assert data and not any(overlaps(legend, d) for d in data)


def by_k(tables):
    return {str(k): {"n": sum(r["n"] for r in t), "ece": 0.1, "table": t} for k, t in tables.items()}


def test_the_in_mission_reliability_has_a_panel_per_k_and_its_legend_on_none():
    corners = [{"predicted": p, "observed": o, "n": 5} for p, o in ((0.02, 0.98), (0.98, 0.02), (0.02, 0.02), (0.98, 0.98))]
    fig = figures.reliability_by_k_figure("spec", by_k({0: TABLE, 15: corners, 25: TABLE, 35: corners}))
    fig.canvas.draw()
    panels = [a for a in fig.axes if a.get_visible()]
    assert [a.get_title() for a in panels] == [f"k = {k}: ECE 0.100, n {n}" for k, n in
                                              ((0, 200), (15, 20), (25, 200), (35, 20))]
    legend = extents(fig, fig.legends)[0]
    r = fig.canvas.get_renderer()
    for a in panels:  # the whole panel: its axes, points, intervals, titles and tick labels
        assert not overlaps(legend, a.get_tightbbox(r))


def test_the_in_mission_reliability_wraps_past_four_panels(tmp_path):
    fig = figures.reliability_by_k_figure("spec", by_k({k: TABLE for k in range(6)}))
    visible = [a for a in fig.axes if a.get_visible()]
    assert len(visible) == 6 and len(fig.axes) == 8  # two rows of four, the last two hidden
