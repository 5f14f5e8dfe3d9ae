"""One rule for numbers (issue 22): every validator of user values refuses inf, NaN, a
bool and a complex the same way, and accepts NumPy's ints and floats as Python's.

The rule is sphconv.values' (``is_real``, ``is_finite_real``, ``is_whole``); each
validator below keeps its own message, and this test holds them to the same answer.
"""
import math

import numpy as np
import pytest
from click.testing import CliRunner

from sphconv import gradient
from sphconv.config.load import parse_study
from sphconv.errors import UserError
from sphconv.fields.registry import check_field_param
from sphconv.kernels import KERNELS
from sphconv.neighbours.cells import CellList

from sphconv.particles import make_particles, n_intervals
from sphconv.run.options import parse_particles_filter
from sphconv import values

X = np.linspace(0.0, 2.0, 21)
VOL = np.full(X.size, 0.1)
F = np.sin(X)

STUDY = """
[study]
name = "t"
[[scenes]]
name = "s"
functions = ["sin"]
methods = ["sph"]
eta = [1.5]
dx = [0.1]
{key} = {value}
"""


def _toml(v):
    """``v`` as a TOML value (TOML has no complex: it is a string there)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (complex, np.complexfloating)):
        return '"1j"'
    f = float(v)
    return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf") if math.isinf(f) else repr(f)


#: name -> (check taking a value that is valid when it is ``good``, ``good``)
NUMBER_CHECKS = {
    "values.number": (lambda v: values.number(v, "k"), 0.5),
    "api h": (lambda v: gradient("sph", X, VOL, F, v), 0.15),
    "api kappa": (lambda v: gradient("sph", X, VOL, F, 0.15, kappa=v), 2.0),
    "api cond_limit": (lambda v: gradient("sph", X, VOL, F, 0.15, cond_limit=v), 1e12),
    "n_intervals dx": (lambda v: n_intervals(0.0, 2.0, v), 0.5),
    "n_intervals a": (lambda v: n_intervals(v, 2.0, 0.5), 0.0),
    "layout jitter": (lambda v: make_particles("jittered", 0.0, 2.0, 0.5, jitter=v), 0.1),
    "layout nd aspect": (lambda v: make_particles("stretched", (0.0, 0.0), (2.0, 2.0), 0.5,
                                                     dim=2, aspect=v), 2.0),
    "field width": (lambda v: check_field_param("tanh", "width", v), 0.1),
    "field nd width": (lambda v: check_field_param("bump", "width", v), 0.1),
    "field nd center": (lambda v: check_field_param("mono", "center", [v, 0.0]), 0.1),
    "cells radius": (lambda v: CellList.build(np.zeros((3, 2)) + np.arange(3)[:, None], v),
                     1.5),
    "study kappa": (lambda v: parse_study(STUDY.format(key="kappa", value=_toml(v))), 2.0),
    "study cond_limit": (lambda v: parse_study(STUDY.format(key="cond_limit",
                                                           value=_toml(v))), 1e12),
}
#: name -> (check of a whole number, a valid one)
WHOLE_CHECKS = {
    "values.integer": (lambda v: values.integer(v, "k"), 3),
    "layout seed": (lambda v: make_particles("jittered", 0.0, 2.0, 0.5, seed=v), 3),
    "layout nd dim": (lambda v: make_particles("nodes", 0.0, 2.0, 0.5, dim=v), 2),
    "kernel dim": (lambda v: KERNELS["cubic_spline"].for_dim(v), 2),
    "field p": (lambda v: check_field_param("power", "p", v), 2),
    "study dim": (lambda v: parse_study(STUDY.format(key="dim", value=_toml(v)
                                                     if not values.is_whole(v) else v)), 1),
}
BAD_NUMBERS = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan, "true": True,
               "false": False, "np.bool_": np.bool_(True), "complex": 1j,
               "np.complex128": np.complex128(1.0), "np.inf": np.float64(np.inf)}
BAD_WHOLE = {**BAD_NUMBERS, "float": 2.0}


@pytest.mark.parametrize("bad", BAD_NUMBERS)
@pytest.mark.parametrize("check", NUMBER_CHECKS)
def test_every_number_check_refuses_inf_nan_bool_and_complex(check, bad):
    call, _ = NUMBER_CHECKS[check]
    with pytest.raises((ValueError, UserError)):
        call(BAD_NUMBERS[bad])


@pytest.mark.parametrize("bad", BAD_WHOLE)
@pytest.mark.parametrize("check", WHOLE_CHECKS)
def test_every_whole_number_check_refuses_the_same_values(check, bad):
    call, _ = WHOLE_CHECKS[check]
    with pytest.raises((ValueError, UserError)):
        call(BAD_WHOLE[bad])


@pytest.mark.parametrize("check", [*NUMBER_CHECKS, *WHOLE_CHECKS])
def test_every_check_accepts_python_and_numpy_numbers(check):
    call, good = {**NUMBER_CHECKS, **WHOLE_CHECKS}[check]
    call(good)
    if not check.startswith("study"):  # TOML has no NumPy types
        call(np.int64(good) if isinstance(good, int) else np.float64(good))


@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "NaN", "infinity"])
def test_text_options_refuse_inf_and_nan(text):
    with pytest.raises(UserError, match="expected a finite number"):
        parse_particles_filter(f"dx={text}")
    from sphconv.cli.main import main

    for args in (["run", "nonexistent.toml", "--budget", text],  # cli.common.FiniteFloat
                 ["compare", "a", "b", "--rtol", text]):  # cli.common.FiniteFloat again
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2 and "Invalid value for" in result.output, result.output
        assert "not a finite number" in result.output or "not in the range" in result.output


def test_the_primitives():
    for v in (1, 1.5, np.int32(2), np.float32(0.5), -0.0):
        assert values.is_real(v) and values.is_finite_real(v)
    for v in (math.inf, np.float64(-np.inf), math.nan):
        assert values.is_real(v) and not values.is_finite_real(v)
    for v in (True, np.bool_(False), 1j, np.complex64(1), "1", None, [1.0]):
        assert not values.is_real(v) and not values.is_finite_real(v)
        assert not values.is_whole(v)
    assert values.is_whole(np.int64(3)) and not values.is_whole(3.0)
    assert values.number(math.inf, "k", allow_inf=True) == math.inf  # a range's open end
    with pytest.raises(UserError, match="expected a finite number"):
        values.number(math.nan, "k", allow_inf=True)


def test_plugin_declarations_and_user_dims_follow_the_one_rule():
    """A plugin's degree, order and dims, and a user function's dims, are whole numbers
    by sphconv.values: a NumPy int is taken (stored as an int), a bool or 1.5 is refused
    (a float is not truncated to a dimension)."""
    from sphconv.fields.user import declared_dims
    from sphconv.plugin.contract import method

    def fn(ctx):
        return None

    um = method(degree=np.int64(1), order=np.int64(0), dims=(np.int64(1), 2))(fn)
    assert um.degree == 1 and type(um.degree) is int and um.dims == (1, 2)
    for bad in ({"degree": True}, {"degree": 1.0}, {"dims": (True,)}, {"dims": (1.5,)},
                {"order": False}):
        with pytest.raises(ValueError):
            method(**{"degree": 1, **bad})(fn)
    for dims, ok in (((1, 2), True), ((np.int64(3),), True), ((1.5, 2.9), False),
                     ((True,), False), ((), False)):
        fn.dims = dims
        if ok:
            assert declared_dims(fn) == tuple(int(d) for d in dims)
        else:
            with pytest.raises(ValueError, match="declares dims"):
                declared_dims(fn)
