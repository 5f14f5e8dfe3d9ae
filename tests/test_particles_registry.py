"""LAYOUTS is the one registry of layouts in every dimension (issue 22, item 2)."""
from __future__ import annotations

import numpy as np
import pytest

import sphconv
from sphconv.particles import DIMS, LAYOUTS, LAYOUTS_ND, LayoutEntry, get_layout, make_particles

# A box every layout can be built on in every dimension it declares (stretched's aspect 4
# needs a whole number of 4 dx on the axes >= 1).
A, B, DX = 0.0, 2.0, 0.125


def test_every_entry_declares_its_dims_and_a_form_for_each():
    assert LAYOUTS and all(isinstance(e, LayoutEntry) for e in LAYOUTS.values())
    for name, entry in LAYOUTS.items():
        assert entry.name == name and entry.dims and set(entry.dims) <= set(DIMS), name
        for d in entry.dims:
            form = entry.form(d)
            assert d in form.dims and form.name == name
        # the forms split the dims: the interval form alone holds 1
        assert sorted(d for f in entry.forms for d in f.dims) == list(entry.dims)


@pytest.mark.parametrize("name,dim", [(n, d) for n, e in LAYOUTS.items() for d in e.dims])
def test_make_particles_builds_every_declared_dim(name, dim):
    x, vol = make_particles(name, A, B, DX, dim=dim, seed=2)
    form = get_layout(name, dim)
    n = sphconv.particles.n_intervals(*((A, B) if dim == 1 else ((A,) * dim, (B,) * dim)),
                                      DX, dim)
    assert x.dtype == vol.dtype == np.float64
    assert x.shape == ((form.count(n, form.check_params({})),) if dim == 1
                       else (form.count(n, form.check_params({})), dim))
    assert vol.shape == (x.shape[0],) and np.all(vol > 0)
    assert np.all((x >= A) & (x <= B))


@pytest.mark.parametrize("name,dim", [(n, d) for n, e in LAYOUTS.items() for d in DIMS
                                      if d not in e.dims])
def test_make_particles_refuses_an_undeclared_dim_naming_the_supported_ones(name, dim):
    dims = LAYOUTS[name].dims
    with pytest.raises(ValueError, match=rf"layout '{name}' .*got dim={dim} \(layouts for "
                                         rf"dim {dim}: ") as err:
        make_particles(name, A, B, DX, dim=dim)
    assert all(str(d) in str(err.value).split("got")[0] for d in dims)
    others = [k for k, e in LAYOUTS.items() if dim in e.dims]
    assert str(err.value).endswith(", ".join(others) + ")")


def test_the_compatibility_views_are_read_only_filters_of_the_one_registry():
    assert list(sphconv.LAYOUTS) == [k for k, e in LAYOUTS.items() if 1 in e.dims]
    assert list(LAYOUTS_ND) == [k for k, e in LAYOUTS.items() if {2, 3} & set(e.dims)]
    assert sphconv.LAYOUTS_ND is LAYOUTS_ND
    # the order of before the one registry, in each view
    assert list(sphconv.LAYOUTS) == ["nodes", "cells", "jittered", "graded", "random",
                                     "pinched"]
    assert list(LAYOUTS_ND) == ["nodes", "cells", "hex", "jittered", "random", "ball",
                                "stretched", "pinched"]
    assert LAYOUTS_ND["nodes"] is LAYOUTS["nodes"].form(2) is LAYOUTS["nodes"].form(3)
    assert sphconv.LAYOUTS["nodes"] is LAYOUTS["nodes"].form(1)
    with pytest.raises(TypeError):
        LAYOUTS_ND["nodes"] = LAYOUTS_ND["cells"]  # type: ignore[index]
    with pytest.raises(KeyError):
        LAYOUTS_ND["graded"]  # noqa: B018 - 1D only
    # every 1D layout builds in 1D by name, as a loop over sphconv.LAYOUTS always did
    for name in sphconv.LAYOUTS:
        assert make_particles(name, A, B, DX)[0].ndim == 1


def test_a_second_form_of_a_dimension_is_refused():
    entry = LAYOUTS["nodes"]
    with pytest.raises(ValueError, match="a second form of a dimension"):
        LayoutEntry("nodes", (*entry.forms, entry.form(2)))
    with pytest.raises(ValueError, match=r"dims must be \(1,\)"):
        sphconv.particles.Layout("x", lambda *a: None, "mixed", dims=(1, 2))
