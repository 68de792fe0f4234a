"""The interpreted kernel's vectorised stage bands equal the compiled kernel's loop.

:func:`slipplan.planning.native_kernel.stage_bands_vectorised` does the arithmetic of
:func:`~slipplan.planning.native_kernel.stage_bands` on whole arrays for the
interpreted tier; the two must give the same numbers, bit for bit, on every constraint
kind: cones and rows, x-only cones and rows (a reference-point object on a line has no
u-dependence in its lateral row), caps.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PROBLEMS

import slipplan
from slipplan.planning import native_kernel as nk
from slipplan.planning.discretisation import discretise
from slipplan.planning.native_backend import _plain


def _arrays(disc):
    st, en = disc.start, disc.end
    return [
        _plain(np.asarray(a, dtype=float))
        for a in (
            st.cone_accel_coef,
            st.cone_v2_coef,
            en.cone_accel_coef,
            en.cone_v2_coef,
            st.cone_radius,
            st.row_accel_coef,
            st.row_v2_coef,
            en.row_accel_coef,
            en.row_v2_coef,
            st.row_bound,
            disc.v2_upper,
            disc.deltas,
        )
    ]


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.stem)
def test_vectorised_bands_equal_the_compiled_loop(path):
    disc = discretise(slipplan.load_problem(path))
    args = _arrays(disc)
    b_loop, cap_loop = nk.stage_bands(*args)
    b_vec, cap_vec = nk.stage_bands_vectorised(*args)
    assert b_vec.shape == b_loop.shape
    np.testing.assert_array_equal(b_vec, b_loop)
    np.testing.assert_array_equal(cap_vec, cap_loop)


def test_vectorised_bands_on_random_coefficients_with_flat_constraints():
    """Random coefficients, with some cones and rows made x-only (|a| below COEFF_TINY)."""
    rng = np.random.default_rng(11)
    N, nc, nr = 60, 3, 4
    ca_s, cx_s, ca_e, cx_e = (rng.normal(size=(N + 1, nc, 2)) for _ in range(4))
    ra_s, rx_s, ra_e, rx_e = (rng.normal(size=(N + 1, nr)) for _ in range(4))
    deltas = rng.uniform(0.001, 0.05, N)
    # x-only constraints at a few stages: a zero acceleration coefficient (and, for
    # the end side, a v2 coefficient that the 2 Delta shift cannot revive)
    ca_s[5, 1] = 0.0
    ca_e[9, 2] = 0.0
    cx_e[9, 2] = 0.0
    ra_s[7, 0] = 0.0
    ra_e[12, 3] = 0.0
    rx_e[12, 3] = 0.0
    rx_s[20, 1] = 0.0
    ra_s[20, 1] = 0.0  # a row that limits nothing
    args = [
        _plain(a)
        for a in (
            ca_s,
            cx_s,
            ca_e,
            cx_e,
            rng.uniform(0.5, 3.0, nc),
            ra_s,
            rx_s,
            ra_e,
            rx_e,
            rng.uniform(0.5, 3.0, nr),
            rng.uniform(0.1, 4.0, N + 1),
            deltas,
        )
    ]
    b_loop, cap_loop = nk.stage_bands(*args)
    b_vec, cap_vec = nk.stage_bands_vectorised(*args)
    np.testing.assert_array_equal(b_vec, b_loop)
    np.testing.assert_array_equal(cap_vec, cap_loop)
    assert np.isinf(b_loop[:, :, 1]).sum() >= 3  # the flat ones really are flat


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.stem)
def test_compiled_interior_check_equals_the_numpy_one(path, monkeypatch):
    # InteriorCheck takes the stages' ends and its interpolated stages through a compiled
    # loop when the compiled kernel is loaded (this module imports it) and through numpy
    # otherwise:
    # the same peaks up to rounding, on a fine grid and a coarse one, on the plan's
    # profile and on one 3 % above it (peaks over 1, the case the check exists for).
    from slipplan.planning import result

    problem = slipplan.load_problem(path)
    interpolated = 0
    for n in (401, 61):
        plan = slipplan.plan(problem, grid_points=n, check_interior=False)
        disc = plan.discretisation
        compiled = result.InteriorCheck(problem, disc)
        assert compiled._kernel is not None
        interpolated += compiled._smooth.size
        with monkeypatch.context() as m:
            m.setattr(result, "_compiled_kernel_loaded", lambda: False)
            reference = result.InteriorCheck(problem, disc)
        assert reference._kernel is None
        for v2 in (plan.v**2, 1.03 * plan.v**2):
            for a, b in zip(compiled.peaks(v2), reference.peaks(v2), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
            # the utilisations at the stages' ends, which the compiled loop takes too
            # and build_plan reuses
            for a, b in zip(compiled.last[1], reference.last[1], strict=True):
                for x, y in zip(a, b, strict=True):
                    np.testing.assert_allclose(x, y, rtol=1e-14, atol=1e-15)
    assert interpolated > 0  # the compiled loop was compared
