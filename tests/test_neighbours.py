"""Sliding-window neighbours (sphconv.neighbours.windows) against brute force
abs(x_i - x_j) < R."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import reference as ref
import sphconv


def _check_against_brute_force(x, radius):
    lo, hi = sphconv.windows(x, radius)
    assert lo.dtype == np.int64 and hi.dtype == np.int64
    brute = ref.brute_neighbours(x, radius)
    for i, nb in enumerate(brute):
        assert lo[i] <= i < hi[i], f"particle {i} is not its own neighbour"
        assert np.array_equal(np.arange(lo[i], hi[i]), nb), (i, lo[i], hi[i], nb)
    return lo, hi


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("n", [1, 2, 7, 200])
def test_random_sorted_positions(seed, n):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(-3.0, 5.0, n))
    for radius in (1e-3, 0.05, 0.3, 1.0, 20.0):
        _check_against_brute_force(x, radius)


@pytest.mark.parametrize("layout", sorted(sphconv.LAYOUTS))
@pytest.mark.parametrize("eta", [0.5, 1.0, 1.5, 2.0, 3.0])
def test_every_layout_and_eta(layout, eta):
    dx = 0.05
    x, _ = sphconv.make_particles(layout, 0.0, 2.0, dx, seed=9)
    lo, hi = _check_against_brute_force(x, 2.0 * eta * dx)
    # The windows are clipped at the ends, not wrapped.
    assert lo[0] == 0 and hi[-1] == x.size


def test_particle_exactly_at_radius_is_excluded():
    # x = 0.25 k and R = 0.5 are exact in binary, so x[i + 2] - x[i] == R exactly:
    # that particle is outside (strict <), the nearest ones (0.25 away) are inside.
    x = np.arange(12) * 0.25
    lo, hi = _check_against_brute_force(x, 0.5)
    for i in range(x.size):
        assert lo[i] == max(0, i - 1) and hi[i] == min(x.size, i + 2), i
    # Just above R every x[i +- 2] joins.
    lo2, hi2 = _check_against_brute_force(x, np.nextafter(0.5, 1.0))
    for i in range(x.size):
        assert lo2[i] == max(0, i - 2) and hi2[i] == min(x.size, i + 3), i


def test_ends_and_extreme_radii():
    x = np.array([-1.0, -0.5, 0.0, 0.1, 2.0, 7.5])
    # R smaller than every gap: only the particle itself.
    lo, hi = _check_against_brute_force(x, 0.05)
    assert np.array_equal(hi - lo, np.ones(x.size, dtype=np.int64))
    # R larger than the span: everybody.
    lo, hi = _check_against_brute_force(x, 100.0)
    assert np.all(lo == 0) and np.all(hi == x.size)
    # An isolated particle at the right end.
    lo, hi = _check_against_brute_force(x, 1.0)
    assert (lo[-1], hi[-1]) == (5, 6)


def test_empty_and_single():
    lo, hi = sphconv.windows(np.array([]), 1.0)
    assert lo.size == hi.size == 0
    lo, hi = sphconv.windows(np.array([3.0]), 1.0)
    assert (lo[0], hi[0]) == (0, 1)


def test_large_offset_positions():
    # Far from the origin the differences x_i - x_j carry absolute rounding of ~eps |x|;
    # windows must still agree with the brute force in the same arithmetic.
    x = 1e6 + np.arange(50) * 0.1
    _check_against_brute_force(x, 0.2)
    _check_against_brute_force(x, 0.25)


@settings(max_examples=150, deadline=None)
@given(gaps=st.lists(st.floats(1e-9, 1.0), min_size=1, max_size=60),
       start=st.floats(-10.0, 10.0),
       radius=st.floats(1e-6, 5.0))
def test_property_equals_brute_force(gaps, start, radius):
    x = start + np.cumsum(gaps)
    x = np.unique(x)  # cumulative sums of tiny gaps can round to equal values
    _check_against_brute_force(x, radius)


def test_package_exports_the_function():
    # sphconv.neighbours is a package (windows.py now, cell lists later); the old import
    # `from sphconv.neighbours import windows` must still give the function.
    import importlib

    from sphconv.neighbours import windows

    assert windows is sphconv.windows and callable(windows)
    assert importlib.import_module("sphconv.neighbours.windows").windows is windows
