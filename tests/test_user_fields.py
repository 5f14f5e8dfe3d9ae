"""User test functions ("module:function" in a scene's functions): the registration check,
the contract's errors, and a study whose user quadratic gives the built-in poly's numbers."""
import itertools
import json
import textwrap

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import sphconv
from sphconv.cli.main import main
from sphconv.config.load import parse_study
from sphconv.errors import ConfigError
from sphconv.fields.registry import make_field
from sphconv.run.study import expand
from sphconv.fields.user import RTOL, check_function

# Each test writes its module under a name of its own: Python caches imported modules.
FUNCS = '''
import numpy as np

def quad(x, c0=0.0, c1=1.0, c2=1.0):
    # the operations of the built-in poly's Horner loop, in its order (sphconv.fields.interval._poly)
    f = (c2 * x + c1) * x + c0
    d = c2 * x + (c2 * x + c1)
    return f, d

def wrong(x):
    return x * x, x          # d/dx x^2 is 2x: half of it

def wrong_y(x):
    f = x[:, 0] * x[:, 1]
    return f, np.stack([x[:, 1], 2.0 * x[:, 0]], axis=1)   # d/dy is x, not 2x

def bump2(x, c=0.5):
    r = x - c
    e = np.exp(-(r * r).sum(axis=1))
    return e, -2.0 * r * e[:, None]
bump2.dims = (2,)

def flat_shape(x):
    return x.sum(), x          # f is a scalar, not (N,)

def nan_f(x):
    return np.full(x.shape[0], np.nan), np.zeros_like(x)

def raises(x):
    raise RuntimeError("boom")

def steep_x(x):
    # d/dy is 1, returned as 0: hidden under d/dx = 1e5 on one shared scale
    return 1e5 * x[:, 0] + x[:, 1], np.stack([np.full(len(x), 1e5), 0.0 * x[:, 1]], axis=1)

SHIFT = 0.0

def shifted(x):
    return (x - SHIFT) ** 2, 2.0 * (x - SHIFT)
'''


_COUNT = itertools.count()


@pytest.fixture
def mod(tmp_path, monkeypatch):
    """A module of user functions in tmp_path, on sys.path; returns its name."""
    name = f"ufields_{next(_COUNT)}"
    (tmp_path / f"{name}.py").write_text(FUNCS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _study(funcs: str, dim=1, extra="") -> str:
    return textwrap.dedent(f"""\
        [study]
        name = "uf"
        [[scenes]]
        name = "s"
        dim = {dim}
        functions = {funcs}
        methods = ["rk1", "rk2"]
        eta = [2.0]
        dx = [0.04]
        timing = {{ budget_s = 0 }}
        {extra}
        """)


def test_exact_gradients_pass_in_1d_and_2d(mod):
    check_function(f"{mod}:quad", 1, 0.0, 2.0)
    check_function(f"{mod}:quad", 1, -1e3, 1e3, {"c0": 1e8})  # large offset: round-off term
    check_function(f"{mod}:bump2", 2, [0.0, 0.0], [1.0, 2.0])
    check_function(lambda x: (np.sin(x), np.cos(x)), 1, 0.0, 2.0)  # a callable, from Python


def test_wrong_gradient_refused_naming_component_and_point(mod):
    with pytest.raises(ValueError) as e:
        check_function(f"{mod}:wrong", 1, 0.0, 2.0)
    msg = str(e.value)
    assert "gradient component 0 (d f / d x) at x = (" in msg
    assert "central difference" in msg and "return the exact gradient" in msg
    with pytest.raises(ValueError, match=r"component 1 \(d f / d y\) at x = \(\S+, \S+\)"):
        check_function(f"{mod}:wrong_y", 2, [0.0, 0.0], [1.0, 1.0])


def test_a_small_gradient_error_is_caught_and_the_tolerance_is_relative(mod):
    # f = x^2 with grad 2x (1 + 10 RTOL): ten times the tolerance, refused; with a
    # relative error of RTOL / 10 it passes (the difference itself is exact to ~1e-10).
    def f(eps):
        return lambda x: (x * x, 2.0 * x * (1.0 + eps))
    with pytest.raises(ValueError, match="exceeds the tolerance"):
        check_function(f(10 * RTOL), 1, 0.0, 2.0)
    check_function(f(RTOL / 10), 1, 0.0, 2.0)


@pytest.mark.parametrize("fn, text", [
    ("flat_shape", r"returned f of shape \(\) for x of shape"),
    ("nan_f", "returned a non-finite f at"),
    ("raises", "raised RuntimeError: boom"),
])
def test_contract_errors_name_the_function(mod, fn, text):
    with pytest.raises(ValueError, match=text) as e:
        check_function(f"{mod}:{fn}", 1, 0.0, 2.0)
    assert f"{mod}:{fn}" in str(e.value)


def test_study_load_refuses_at_the_function_key(mod):
    with pytest.raises(ConfigError) as e:
        parse_study(_study(f'["power", "{mod}:wrong"]'))
    assert "scenes[0].functions[1]" in str(e.value) and "gradient component 0" in str(e.value)
    with pytest.raises(ConfigError, match=r"functions\[0\].*declares dims = \(2,\), not dim 1"):
        parse_study(_study(f'["{mod}:bump2"]'))
    with pytest.raises(ConfigError, match="no module named 'nosuchmod'"):
        parse_study(_study('["nosuchmod:f"]'))
    with pytest.raises(ConfigError, match=r"functions\[0\]\.label"):
        parse_study(_study(f'[{{ name = "{mod}:quad", label = "" }}]'))


def test_params_label_and_case_columns(mod):
    study = parse_study(_study(f'[{{ name = "{mod}:quad", c2 = 2.0 }}, '
                               f'{{ name = "{mod}:quad", label = "mine" }}]'))
    f0, f1 = study.scenes[0].functions
    assert f0.label == f"{mod}:quad(c2=2)" and f1.label == "mine"
    case = next(c for _, c in expand(study)[0])
    assert case.function_name == f"{mod}:quad" and json.loads(case.function_params) == {"c2": 2.0}
    f, g = case.field()(np.array([0.0, 1.0]))  # kwargs reach the function
    assert f.tolist() == [0.0, 3.0] and g.tolist() == [1.0, 5.0]
    # 2D: a user function gets x (N, d) and its gradient is checked to be (N, d)
    f2, g2 = make_field(f"{mod}:bump2")(np.zeros((3, 2)))
    assert f2.shape == (3,) and g2.shape == (3, 2)
    with pytest.raises(ValueError, match=r"takes x of shape \(N, 2\)"):
        make_field(f"{mod}:bump2")(np.zeros(3))


def test_built_in_functions_unchanged():
    spec = make_field("poly", coeffs=[0.0, 1.0, 1.0])
    assert spec.label == "poly(coeffs=[0;1;1])" and spec.dims == (1,)
    assert spec.params_json == '{"c": 0.0, "coeffs": [0.0, 1.0, 1.0]}'


def test_study_with_a_user_function_gives_the_built_in_numbers(mod, tmp_path):
    """1D, 51 particles, rk1 and rk2: the user's quadratic evaluates f and f' with the
    operations of poly's Horner loop in the same order, so the errors are bit-identical
    (asserted exactly, not within round-off)."""
    cfg = tmp_path / "uf.toml"
    cfg.write_text(_study(f'[{{ name = "poly", coeffs = [0.0, 1.0, 1.0] }}, "{mod}:quad"]'))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["run", str(cfg), "--out", str(out), "-q", "--budget", "0"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out / "cases.csv")
    assert set(df["status"]) <= {"ok", "roundoff"} and len(df) == 4
    assert (df["n_particles"] == 51).all()
    for method in ("rk1", "rk2"):
        rows = df[df["method"] == method].set_index("function_name")
        for col in ("rmse", "rmse_interior", "max_error", "l1"):
            assert rows.loc["poly", col] == rows.loc[f"{mod}:quad", col], (method, col)
    assert df[df["method"] == "rk1"]["rmse"].min() > 1e-6  # a real error, not 0 == 0
    assert sphconv.check_function is check_function


def test_2d_study_with_a_user_function(mod, tmp_path):
    """2D (121 nodes of [0, 1]^2): the user's function gets x (N, 2) and its gradient is
    compared as the built-ins' are; the case runs and names the function by its label."""
    cfg = tmp_path / "uf2.toml"
    cfg.write_text(_study(f'[{{ name = "{mod}:bump2", label = "bump" }}]', dim=2)
                   .replace('methods = ["rk1", "rk2"]', 'methods = ["rk1"]')
                   .replace("dx = [0.04]", "dx = [0.1]\ndomain = [0.0, 1.0]"))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["run", str(cfg), "--out", str(out), "-q", "--budget", "0"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    row = pd.read_csv(out / "cases.csv").iloc[0]
    assert (row["function"], row["n_particles"], row["status"]) == ("bump", 121, "ok")
    assert 0 < row["rmse"] < 0.1  # a first-order error of a gradient of size ~0.9


def test_each_component_is_checked_on_its_own_scale(mod):
    with pytest.raises(ValueError, match="component 1"):
        check_function(f"{mod}:steep_x", 2, [0.0, 0.0], [1.0, 1.0])


@pytest.mark.slow
def test_editing_a_user_function_recomputes_its_cases(tmp_path):
    from study_runs import as_in_a_new_process

    from sphconv.results.store import read_cases

    name = "ufields_edit_recompute"
    (tmp_path / f"{name}.py").write_text(FUNCS)  # beside the study file
    cfg = tmp_path / "s.toml"
    cfg.write_text(textwrap.dedent(f"""
        [study]
        name = "edit"
        [[scenes]]
        name = "s"
        domain = [0.0, 1.0]
        functions = ["{name}:shifted", {{ name = "power", p = 2 }}]
        methods = ["kgc"]
        eta = [1.5]
        dx = [0.1]
        timing = {{ budget_s = 0.001, min_repeats = 2, max_repeats = 3 }}
        """))

    def run():
        r = CliRunner().invoke(main, ["run", str(cfg), "--out", str(tmp_path / "o"), "-q"],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.output
        return read_cases(tmp_path / "o").set_index("function_name")

    first = run()
    (tmp_path / f"{name}.py").write_text(FUNCS.replace("SHIFT = 0.0", "SHIFT = 0.25"))
    as_in_a_new_process(name)
    second = run()
    spec = f"{name}:shifted"
    assert second.loc[spec, "case_id"] != first.loc[spec, "case_id"]
    assert second.loc["power", "case_id"] == first.loc["power", "case_id"]
