"""The Fig. 7 search's shortcut, checked against the runs it stands for.

``benchmarks/fig7b_search.py`` does not bisect the block's friction: it reads, from one
unrestricted run with a block that cannot slip, the friction interval in which the real
run first slips inside the paper's window. That rests on the unrestricted motion not
depending on the friction until the block slips. Here the interval is checked by
simulating the real runs at friction values inside and on either side of it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

import slipplan

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def search():
    spec = importlib.util.spec_from_file_location(
        "fig7b_search", ROOT / "benchmarks" / "fig7b_search.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_friction_window_is_where_the_unrestricted_run_slips_in_time(search):
    base = slipplan.load_problem(search.PROBLEM)
    (px, py) = base.objects[0].position
    geo = dict(
        amplitude=base.course.amplitude,
        wavenumber=base.course.wavenumber,
        x_end=base.course.x_end,
        px=px,
        py=py,
    )
    lo, hi = search.demand_window(search.variant(base, **geo, mu=1.0))
    assert 0 < lo < hi

    def first_slip(mu):
        run = slipplan.simulate(
            search.variant(base, **geo, mu=mu), "greedy", limiter=False, stop_time=search.STOP_A
        )
        return run.first_slip_time

    inside = first_slip(0.5 * (lo + hi))
    assert inside is not None and search.T_LO <= inside <= search.T_HI
    below = first_slip(0.97 * lo)
    assert below is not None and below < search.T_LO
    above = first_slip(1.03 * hi)
    assert above is None or above > search.T_HI
