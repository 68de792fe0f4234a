"""Plots people read: what binds where, limits off the scale, references under visible
data, legends outside the data, a time-domain panel, waypoints and stops marked."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PROBLEMS, ROOT

from slipplan.planning import plan
from slipplan.plotting import binding_colors, pyplot
from slipplan.problem import load_problem
from slipplan.tracking import simulate

plt = pyplot()


def problem(stem):
    return load_problem(ROOT / "problems" / f"{stem}.toml")


def axes_by_title(fig):
    return {ax.get_title(): ax for ax in fig.axes if ax.get_title()}


def legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


@pytest.fixture(scope="module")
def waiter():
    p = plan(problem("waiter_tray"))
    fig = p.plot()
    yield p, fig
    plt.close(fig)


def test_speed_curve_is_coloured_by_what_binds(waiter):
    p, fig = waiter
    ax = axes_by_title(fig)["Speed along the course, coloured by the constraint that binds "
                            "(share of the time)"]
    (lc,) = [c for c in ax.collections if len(c.get_segments()) == p.n_points - 1]
    colors = binding_colors(p.binding)
    expected = np.array([plt.matplotlib.colors.to_rgba(colors[str(b)]) for b in p.binding[:-1]])
    np.testing.assert_allclose(lc.get_colors(), expected)
    texts = legend_texts(ax)
    for label, share in p.binding_share().items():
        if share >= 0.005:
            assert any(f"{100 * share:.0f} %" in t for t in texts), label


def test_limits_above_the_plot_are_said_so(waiter):
    p, fig = waiter
    ax = fig.axes[0]
    top = ax.get_ylim()[1]
    texts = legend_texts(ax)
    rows = p.limit_curves()["rows"]
    assert rows.min() > top  # the rotational limit lies above the axis everywhere ...
    assert f"rotational-slip limit: above the plot (lowest {rows.min():.3g} m/s)" in texts
    assert "friction limit (^ where above the plot)" in texts  # ... friction in places
    markers = [ln for ln in ax.lines if ln.get_marker() == "^" and len(ln.get_xdata())]
    assert markers and all(np.all(np.asarray(ln.get_ydata()) == top) for ln in markers)


def test_data_are_drawn_over_their_references_and_legends_beside_it(waiter):
    p, fig = waiter
    ax = axes_by_title(fig)["Utilisation per object (nominal mu)"]
    refs = [ln for ln in ax.lines if ln.get_label().startswith(("1:", "1 / margin"))]
    data = [ln for ln in ax.lines if ln.get_label().startswith("slip ")]
    assert len(refs) == 2 and data
    # the data over their (thinner, dashed) references: a utilisation that rides at 1
    # shows in its own colour (issue 24), the reference through its translucency
    assert max(r.get_zorder() for r in refs) < min(d.get_zorder() for d in data)
    assert max(r.get_linewidth() for r in refs) < min(d.get_linewidth() for d in data)
    assert all(d.get_alpha() is not None and d.get_alpha() < 1 for d in data)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for a in fig.axes:
        leg = a.get_legend()
        if leg is not None and a.get_title() != "Course, coloured by planned speed":
            assert leg.get_window_extent(renderer).x0 >= a.get_window_extent(renderer).x1


def test_time_domain_panels_are_the_plan_in_time(waiter):
    p, fig = waiter
    titles = axes_by_title(fig)
    speeds = {ln.get_label(): ln for ln in titles["Speeds against time"].lines}
    np.testing.assert_array_equal(speeds["speed v"].get_xdata(), p.t)
    np.testing.assert_array_equal(speeds["left wheel"].get_ydata(), p.v_left)
    accel = {ln.get_label(): ln for ln in titles["Acceleration against time"].lines}
    assert accel["path acceleration a"].get_drawstyle() == "steps-post"


def test_waypoints_and_curvature_jump_stops_are_marked():
    wp = plan(problem("warehouse_waypoints"))
    fig = wp.plot()
    course_ax = axes_by_title(fig)["Course, coloured by planned speed"]
    (marks,) = [ln for ln in course_ax.lines if ln.get_label() == "waypoints"]
    np.testing.assert_allclose(marks.get_xydata(), wp.problem.course.points)
    plt.close(fig)
    box = plan(problem("delivery_box_bottle"), curvature_jump="stop")
    assert box.stops
    fig = box.plot()
    course_ax = axes_by_title(fig)["Course, coloured by planned speed"]
    (stops,) = [ln for ln in course_ax.lines if ln.get_label() == "stop at a curvature jump"]
    where = box.problem.course.evaluate(np.asarray(box.stops))
    np.testing.assert_allclose(stops.get_xydata(), np.column_stack([where.x, where.y]))
    speed_ax = fig.axes[0]
    assert [ln.get_xdata()[0] for ln in speed_ax.lines if ln.get_linestyle() == ":"] == list(
        box.stops)
    plt.close(fig)


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_every_bundled_problem_draws(path, tmp_path):
    out = tmp_path / "p.png"
    p = plan(load_problem(path))
    fig = p.plot()
    fig.savefig(out, dpi=40)
    plt.close(fig)
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_run_figure_says_first_that_the_load_was_lost():
    run = simulate(problem("paper_round"), "curvature")
    fig = run.plot()
    title = fig.get_suptitle()
    assert title.startswith("LOAD LOST: block")
    disp = axes_by_title(fig)["Carried objects: distance from where they stood"]
    assert "block is lost (slid too far)" in legend_texts(disp)
    assert any(t.startswith("max_slip_distance 30 mm") for t in legend_texts(disp))
    plt.close(fig)
