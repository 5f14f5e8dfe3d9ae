"""Python API messages of sphconv.particles and sphconv.fields.registry (issue 12, class 7):
every bad argument is a ValueError that names the argument and what is allowed,
never a TypeError of Python's own ("must be real number, not str"), a message naming
a private function (``_jittered() got an unexpected keyword argument``) or a silent
cast (a complex ``x``).

Written as a class: every public entry point, every argument, every kind of bad value.
"""
import re

import numpy as np
import pytest

from sphconv.fields.registry import FIELDS, make_field
from sphconv.particles import get_layout, make_particles, n_intervals, voronoi_volumes

X = np.linspace(0.0, 2.0, 5)
RNG = np.random.default_rng(0)

#: name -> (call taking keyword arguments, valid arguments)
ENTRIES = {
    "make_particles": (lambda **kw: make_particles(**kw),
                       {"layout": "jittered", "a": 0.0, "b": 2.0, "dx": 0.1, "seed": 0,
                        "volumes": "voronoi", "jitter": 0.1, "base": "nodes"}),
    "n_intervals": (n_intervals, {"a": 0.0, "b": 2.0, "dx": 0.1}),
    "voronoi_volumes": (voronoi_volumes, {"x": X, "a": 0.0, "b": 2.0}),
    "make_field": (lambda **kw: make_field("tanh", **kw),
                   {"c": 1.0, "width": 0.1, "scale": 1.0, "offset": 0.0}),
    "make_field(poly)": (lambda **kw: make_field("poly", **kw), {"coeffs": [1.0, 2.0], "c": 0.0}),
    "make_field(power)": (lambda **kw: make_field("power", **kw), {"p": 2}),
    "FieldSpec()": (lambda x: make_field("sin")(x), {"x": X}),
    "Field.evaluate": (lambda **kw: FIELDS["exp"].evaluate(X, **kw),
                       {"k": 1.0, "c": 0.0, "scale": 1.0, "offset": 0.0}),
    "Layout.build": (lambda **kw: get_layout("graded").build(0.0, 2.0, 20, 0.1, RNG, **kw),
                     {"ratio": 1.1}),
}
BAD = {"str": "abc", "complex": 1j, "nan": float("nan"), "inf": float("inf"), "bool": True,
       "list": [1.0, "x"], "table": {"a": 1}, "none": None}
#: (argument, bad value) pairs that are allowed: None volumes is the layout's default.
ALLOWED = {("volumes", "none")}
PRIVATE = re.compile(r"\b_[a-z]\w*\(\)")  # a private function named in a message


def _cases():
    for entry, (_, valid) in ENTRIES.items():
        for arg in valid:
            for bad in BAD:
                if (arg, bad) not in ALLOWED:
                    yield pytest.param(entry, arg, bad, id=f"{entry}-{arg}-{bad}")


def test_every_entry_accepts_its_valid_arguments():
    for _entry, (call, valid) in ENTRIES.items():
        call(**valid)


@pytest.mark.parametrize("entry,arg,bad", list(_cases()))
def test_a_bad_argument_is_a_value_error_naming_it(entry, arg, bad):
    call, valid = ENTRIES[entry]
    with pytest.raises(ValueError) as e:
        call(**dict(valid, **{arg: BAD[bad]}))
    msg = str(e.value)
    assert arg in msg, msg
    assert "must be real number, not" not in msg and not PRIVATE.search(msg), msg


@pytest.mark.parametrize("entry", ["make_particles", "make_field", "Field.evaluate",
                                   "Layout.build"])
def test_an_unknown_keyword_is_named_with_the_allowed_ones(entry):
    call, valid = ENTRIES[entry]
    with pytest.raises(ValueError) as e:
        call(**dict(valid, jiter=0.1))
    msg = str(e.value)
    assert "'jiter'" in msg and not PRIVATE.search(msg) and "unexpected keyword" not in msg, msg


@pytest.mark.parametrize("x", [np.array([1.0 + 2.0j]), np.array(["1.0"]), [None],
                               np.array([np.nan])])
def test_a_field_is_evaluated_only_at_finite_real_x(x):
    with pytest.raises(ValueError, match="^x must be"):
        make_field("power")(x)


@pytest.mark.parametrize("args,match", [
    ((0.0, 2.0, 5e-324), "MAX_INTERVALS"),           # (b - a) / dx overflows to inf
    ((0.0, 2.0, 1e-300), "MAX_INTERVALS"),
    ((-1e308, 1e308, 1.0), "overflows float64"),     # b - a overflows
    ((1e16, 1e16 + 4.0, 0.5), "float64 resolution"),  # particles would coincide
    ((0.0, 2.0, 0.0), "dx must be positive"),
])
def test_sizes_that_explode_are_value_errors_before_anything_is_built(args, match):
    for call in (n_intervals, lambda a, b, dx: make_particles("nodes", a, b, dx)):
        with pytest.raises(ValueError, match=match):
            call(*args)


def test_layout_limits_are_checked_before_building():
    with pytest.raises(ValueError, match="beyond float64"):
        make_particles("graded", 0.0, 2.0, 0.001, ratio=1e10)
    with pytest.raises(ValueError, match="at least 3 intervals"):
        make_particles("pinched", 0.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="at least 3 intervals"):
        get_layout("pinched").check_size(2, {"gap": 1e-12})
