"""The figures' defects of issue 24, checked on their artists (titles, legends, colours,
axis limits against the data drawn), not only that a PNG was written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb

import slipplan
from slipplan.course import Sine
from slipplan.plotting import ROBOT_LIMIT_COLORS, pyplot, utilisation_panel

ROOT = Path(__file__).resolve().parents[1]
SINE = ROOT / "problems" / "paper_sine.toml"


@pytest.fixture(scope="module")
def plt():
    return pyplot()


@pytest.fixture(scope="module")
def greedy():
    return slipplan.simulate(slipplan.load_problem(SINE), "greedy")


def _legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_run_titles_give_the_runs_time_and_name_each_plan(plt, greedy):
    fig = greedy.plot()
    title = fig._suptitle.get_text()
    assert f"completed in {greedy.completion_time:.2f} s" in title
    assert f"nominal plan {greedy.reference_time:.2f} s" in title
    assert "tracked plan" not in title  # greedy tracks no plan
    plt.close(fig)
    problem = slipplan.load_problem(ROOT / "problems" / "paper_sec62.toml")
    run = slipplan.simulate(problem, "plan")
    fig = run.plot()
    title = fig._suptitle.get_text()
    assert run.tracked_time != pytest.approx(run.reference_time, abs=0.005)
    assert f"tracked plan {run.tracked_time:.2f} s" in title
    assert f"nominal plan {run.reference_time:.2f} s" in title
    assert f"completed in {run.completion_time:.2f} s" in title
    plt.close(fig)


def test_a_limit_far_above_the_plot_is_named_as_none(plt):
    """A near-straight course: the friction circle allows 370 m/s; the legend says the
    limit is nowhere under 100 m/s instead of printing a speed no robot has."""
    problem = slipplan.load_problem(SINE).replace(course=Sine(1e-7, 4.19, 3.0))
    fig = slipplan.plan(problem).plot()
    texts = _legend_texts(fig.axes[0])
    lows = [float(x) for t in texts for x in re.findall(r"lowest ([0-9.e+-]+) m/s", t)]
    assert all(v <= 100.0 for v in lows), texts
    assert "friction limit: above the plot (nowhere under 100 m/s)" in texts
    plt.close(fig)


def _achromatic(rgb) -> bool:
    return max(rgb) - min(rgb) < 0.1


def test_the_robots_speed_caps_are_told_apart():
    """max_speed, stop and wheel speed in the binds band: two greys must differ in
    lightness by 0.4 at least (dark grey beside black read as one)."""
    names = ("wheel_speed", "max_speed", "stop")
    rgbs = {n: to_rgb(ROBOT_LIMIT_COLORS[n]) for n in names}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ca, cb = rgbs[a], rgbs[b]
            if _achromatic(ca) and _achromatic(cb):
                assert abs(np.mean(ca) - np.mean(cb)) >= 0.4, (a, b)
            else:
                assert np.linalg.norm(np.subtract(ca, cb)) >= 0.3, (a, b)


def test_a_single_object_at_utilisation_one_is_drawn_over_its_reference(plt):
    plan = slipplan.plan(slipplan.load_problem(SINE))
    assert float(np.max(plan.slip_util["block"])) == pytest.approx(1.0, abs=1e-3)
    fig, ax = plt.subplots()
    utilisation_panel(ax, plan)
    data = [ln for ln in ax.get_lines() if ln.get_label() == "slip block"]
    refs = [ln for ln in ax.get_lines() if ln.get_label().startswith("1: about")]
    assert len(data) == 1 and len(refs) == 1
    assert data[0].get_zorder() > refs[0].get_zorder()
    assert data[0].get_linewidth() > refs[0].get_linewidth()
    plt.close(fig)


def test_the_run_figures_acceleration_axis_fits_its_data(plt):
    """waiter_tray's greedy run: the bounds stay within 3.44 m/s^2, under the clip at
    2 mu g = 15.7 m/s^2; the axis follows the data."""
    run = slipplan.simulate(slipplan.load_problem(ROOT / "problems" / "waiter_tray.toml"),
                            "greedy")
    fig = run.plot()
    ax = next(a for a in fig.axes if a.get_ylabel() == "acceleration [m/s^2]")
    peak = max(float(np.max(np.abs(np.asarray(ln.get_ydata(), dtype=float))))
               for ln in ax.get_lines())
    low, high = ax.get_ylim()
    assert high == pytest.approx(-low)
    assert peak <= high <= 1.1 * peak, (peak, high)
    plt.close(fig)


def test_the_plan_figures_title_gives_each_margin(plt):
    plan = slipplan.plan(slipplan.load_problem(ROOT / "problems" / "delivery_box_bottle.toml"))
    fig = plan.plot()
    title = fig._suptitle.get_text()
    for kind in ("friction", "rotation", "tipping"):
        assert f"{kind} {plan.margins_achieved[kind]:#.3g} x" in title
    plt.close(fig)
