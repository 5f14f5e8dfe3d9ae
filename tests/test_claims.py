"""Claims as data: every kind passes on data that satisfies it and fails on data that does not.

The cases tables are synthetic with known answers (slopes, ratios, statuses chosen by
hand); nothing runs the engine.
"""
import json
import math
import re
import tomllib

import numpy as np
import pandas as pd
import pytest

from sphconv import claims
from sphconv.claims import check, evaluate, format_check, validate_expectation
from sphconv.errors import ConfigError, UserError

DX = 0.1 * 0.5 ** np.arange(6)


def _rows(scene, function, method, eta, values, status=None, time_scale=1.0):
    out = []
    for k, (d, v) in enumerate(zip(DX, values)):
        out.append({
            "scene": scene, "function": function, "function_name": "power",
            "method": method, "kernel": "cubic_spline", "kappa": 2.0, "eta": eta,
            "layout": "nodes", "jitter": 0.0, "ratio": math.nan, "volumes": "dx",
            "a": 0.0, "b": 2.0, "cond_limit": 1e12, "singular": "nan", "seed": 0,
            "dx": float(d), "n_particles": int(round(2 / d)) + 1, "h": eta * d,
            "rmse": v, "rmse_finite": v, "rmse_interior": v, "max_error": 2 * v, "l1": v / 2,
            "roundoff_floor": 1e-15 / (eta * d),
            "status": "ok" if status is None else status[k],
            "n_singular": 0 if status is None or status[k] == "ok" else 4, "message": "",
            "time_s": time_scale * 1e-6 * eta / d,
        })
    return out


FLOOR = 1e-15 / DX


@pytest.fixture(scope="module")
def cases():
    """Scene 's': the quadratic (figure 2 like); scene 't': the cubic (figure 3 like)."""
    q, c = "power(p=2)", "power(p=3)"
    rows = []
    for eta in (1.0, 2.0):
        # three first-order corrections: slope 2, RMSE within 10% of each other
        for method, coef in (("kgc", 1.0), ("cgck", 1.1), ("rk1", 0.95)):
            rows += _rows("s", q, method, eta, coef * eta * DX ** 2)
        # W2 exact to round-off (twice the floor), three times the cost of kgc
        rows += _rows("s", q, "rk2", eta, 2 * FLOOR / eta, status=["roundoff"] * DX.size,
                      time_scale=3.0)
    rows += _rows("s", q, "rk2", 0.5, [math.nan] * DX.size, status=["singular"] * DX.size)
    rows += _rows("s", q, "cgck", 0.5, DX ** 2, status=["fallback"] * DX.size)
    rows += _rows("s", q, "sph", 1.0, 0.5 + 0 * DX)  # stagnates: slope 0
    # cubic: W2 of order ~4 (best at eta 3, slope rising with eta), W1 of order 2
    for eta, coef, p in ((1.0, 3.0, 3.8), (2.0, 1.0, 4.0), (3.0, 0.5, 4.2)):
        rows += _rows("t", c, "rk2", eta, coef * DX ** p, time_scale=3.0 * eta)
    for eta in (1.0, 2.0, 3.0):
        rows += _rows("t", c, "rk1", eta, eta * DX ** 2, time_scale=eta)
    return pd.DataFrame(rows)


def verdict(cases, scene, **entry):
    """Evaluate one expectation in ``scene``; return (verdict, measured)."""
    entry.setdefault("claim", "a claim")
    df = evaluate(cases, [{"name": scene, "expect": [entry]}])
    assert len(df) == 1
    return df.iloc[0]["verdict"], df.iloc[0]["measured"]


def passes(cases, scene, **entry):
    v, measured = verdict(cases, scene, **entry)
    assert v == "pass", measured
    return measured


def fails(cases, scene, **entry):
    v, measured = verdict(cases, scene, **entry)
    assert v == "fail", measured
    return measured


FIRST = {"method": ["kgc", "cgck", "rk1"], "eta": [1.0, 2.0]}


# ------------------------------------------------------------------ slope


def test_slope(cases):
    # exact power laws: the fitted slope is 2 to ~1e-12, so [1.9, 2.1] is generous
    passes(cases, "s", kind="slope", select=FIRST, range=[1.9, 2.1])
    passes(cases, "s", kind="slope", select=FIRST, range=[1.9, 2.1], ci=True)
    passes(cases, "s", kind="slope", select=FIRST, range=[1.9, 2.1], use="all")
    fails(cases, "s", kind="slope", select=FIRST, range=[2.5, 3.0])
    m = fails(cases, "s", kind="slope", select={"method": "rk2", "eta": 0.5}, range=[0, 9])
    assert "singular" in m


def test_slope_with_infinite_bound(cases):
    passes(cases, "t", kind="slope", select={"method": "rk2"}, range=[3.5, math.inf])


# ------------------------------------------------------------------ max_rmse


def test_max_rmse(cases):
    # kgc eta 1 at the finest dx (0.1/32): rmse = dx^2 = 9.8e-6
    passes(cases, "s", kind="max_rmse", select={"method": "kgc", "eta": 1.0}, dx="finest",
           max=1e-5)
    fails(cases, "s", kind="max_rmse", select={"method": "kgc", "eta": 1.0}, dx="finest",
          max=9e-6)
    # without the dx filter the coarsest level (1e-2) is in too
    fails(cases, "s", kind="max_rmse", select={"method": "kgc", "eta": 1.0}, max=1e-3)
    passes(cases, "s", kind="max_rmse", select={"method": "kgc", "eta": 1.0},
           dx=[0.0, 0.01], max=1e-4)
    passes(cases, "s", kind="max_rmse", select={"method": "kgc", "eta": 1.0}, column="l1",
           dx="finest", max=5e-6)  # l1 = rmse / 2 here


def test_max_rmse_nan_fails(cases):
    m = fails(cases, "s", kind="max_rmse", select={"method": "rk2", "eta": 0.5}, max=1.0)
    assert "NaN" in m and "singular" in m


# ------------------------------------------------------------------ exact


def test_exact(cases):
    passes(cases, "s", kind="exact", select={"method": "rk2", "eta": [1.0, 2.0]})
    # rk2's rmse is 2e-15/(eta dx) <= 3.2e-13: 1e-12 holds, 1e-13 does not
    passes(cases, "s", kind="exact", select={"method": "rk2", "eta": [1.0, 2.0]}, max=1e-12)
    fails(cases, "s", kind="exact", select={"method": "rk2", "eta": [1.0, 2.0]}, max=1e-13)
    # twice the floor: within 10x (default) but not within 1x
    fails(cases, "s", kind="exact", select={"method": "rk2", "eta": 1.0}, floor_factor=1.0)
    fails(cases, "s", kind="exact", select={"method": "kgc"})
    fails(cases, "s", kind="exact", select={"method": "rk2"})  # eta 0.5 is NaN


# ------------------------------------------------------------------ agree


def test_agree(cases):
    # coefficients 1.0, 1.1, 0.95: max/min = 1.158 at every dx, slopes identical
    m = passes(cases, "s", kind="agree", select=FIRST, factor=1.2, slope_tol=0.01)
    assert "eta=1" in m and "eta=2" in m  # checked per eta
    fails(cases, "s", kind="agree", select=FIRST, factor=1.1)
    passes(cases, "s", kind="agree", select=FIRST, slope_tol=1e-6)
    # with sph (slope 0) in the set the slopes disagree
    fails(cases, "s", kind="agree", select={"method": ["kgc", "sph"], "eta": 1.0},
          slope_tol=0.5)


def test_agree_needs_two_series_per_group(cases):
    m = fails(cases, "s", kind="agree", select={"method": "kgc"}, factor=10.0)
    assert "only one series" in m


def test_agree_across_eta(cases):
    # kgc at eta 2 has twice the rmse of eta 1: a factor 2 (+ float rounding) apart
    passes(cases, "s", kind="agree", select={"method": "kgc", "eta": [1.0, 2.0]},
           across="eta", factor=2.0 + 1e-9)
    fails(cases, "s", kind="agree", select={"method": "kgc", "eta": [1.0, 2.0]},
          across="eta", factor=1.9)


def test_agree_skips_round_off_levels(cases):
    # rk2 at eta 1 and 2 are pure round-off: no level is left to compare
    m = fails(cases, "s", kind="agree", select={"method": "rk2", "eta": [1.0, 2.0]},
              across="eta", factor=100.0)
    assert "round-off" in m


# ------------------------------------------------------------------ singular


def test_singular(cases):
    passes(cases, "s", kind="singular", select={"method": "rk2", "eta": 0.5})
    fails(cases, "s", kind="singular", select={"method": "rk2", "eta": 1.0})
    passes(cases, "s", kind="singular", select={"method": "kgc"}, expected=False)
    fails(cases, "s", kind="singular", select={"eta": 0.5}, expected=False)
    # particles fixed by the fallback policy were still flagged
    passes(cases, "s", kind="singular", select={"method": "cgck", "eta": 0.5})


# ------------------------------------------------------------------ not_converge


def test_not_converge(cases):
    passes(cases, "s", kind="not_converge", select={"method": "rk2", "eta": 0.5})
    passes(cases, "s", kind="not_converge", select={"method": "sph"})  # slope 0 < 0.5
    fails(cases, "s", kind="not_converge", select={"method": "kgc"})
    m = fails(cases, "s", kind="not_converge", select={"method": "rk2", "eta": 1.0})
    assert "round-off" in m  # exact is not "does not converge"
    fails(cases, "s", kind="not_converge", select={"method": "sph"}, below=-0.5)


# ------------------------------------------------------------------ compare


def test_compare_slopes(cases):
    passes(cases, "t", kind="compare", a={"method": "rk2"}, b={"method": "rk1"}, by=["eta"])
    # rk2's slopes (3.8..4.2) exceed rk1's (2) by at least 1.8 but not by 2
    passes(cases, "t", kind="compare", a={"method": "rk2"}, b={"method": "rk1"}, margin=1.7)
    fails(cases, "t", kind="compare", a={"method": "rk2"}, b={"method": "rk1"}, margin=1.9)
    fails(cases, "t", kind="compare", a={"method": "rk1"}, b={"method": "rk2"})
    passes(cases, "t", kind="compare", a={"method": "rk1"}, b={"method": "rk2"},
           relation="less")


def test_compare_columns(cases):
    # run time: rk2 costs 3x rk1 at the same eta
    passes(cases, "t", kind="compare", quantity="time_s", a={"method": "rk2"},
           b={"method": "rk1"}, by=["eta"])
    passes(cases, "t", kind="compare", quantity="time_s", a={"method": "rk2"},
           b={"method": "rk1"}, by=["eta"], margin=2.9)
    fails(cases, "t", kind="compare", quantity="time_s", a={"method": "rk2"},
          b={"method": "rk1"}, by=["eta"], margin=3.1)
    # larger support costs run time: eta 3 slower than eta 1 at every dx
    passes(cases, "t", kind="compare", quantity="time_s", a={"method": "rk2", "eta": 3.0},
           b={"method": "rk2", "eta": 1.0})
    # accuracy: rk2 below rk1 at every dx, by at least 10x
    passes(cases, "t", kind="compare", quantity="rmse", relation="less", a={"method": "rk2"},
           b={"method": "rk1"}, by=["eta"], margin=10.0)
    fails(cases, "t", kind="compare", quantity="rmse", a={"method": "rk2"},
          b={"method": "rk1"}, by=["eta"])


def test_compare_without_pairs_fails(cases):
    m = fails(cases, "t", kind="compare", a={"method": "rk2", "eta": 1.0},
              b={"method": "rk1", "eta": 2.0}, by=["eta"])
    assert "no (a, b) pairs" in m


# ------------------------------------------------------------------ best


def test_best(cases):
    passes(cases, "t", kind="best", select={"method": "rk2"}, expected=3.0, quantity="rmse")
    passes(cases, "t", kind="best", select={"method": "rk2"}, expected=3, quantity="rmse",
           dx="finest")
    fails(cases, "t", kind="best", select={"method": "rk2"}, expected=2.0, quantity="rmse")
    passes(cases, "t", kind="best", select={"method": "rk2"}, expected=3.0)  # slope 4.2
    fails(cases, "t", kind="best", select={"method": "rk2"}, expected=1.0)
    # the cheapest eta is 1
    passes(cases, "t", kind="best", select={"method": "rk2"}, expected=1.0, quantity="time_s")
    # per method: for rk1 too eta 1... no: rk1's rmse grows with eta, so eta 1 is best
    fails(cases, "t", kind="best", expected=3.0, quantity="rmse")
    m = fails(cases, "t", kind="best", select={"method": "rk2"}, expected=7.0)
    assert "no series with eta = 7" in m


# ------------------------------------------------------------------ common behaviour


def test_a_selection_matching_nothing_fails_and_says_what_exists(cases):
    m = fails(cases, "s", kind="slope", select={"method": "kgx"}, range=[1, 3])
    assert "kgc" in m and "kgx" in m
    m = fails(cases, "s", kind="exact", select={"method": "kgc", "eta": 7.0})
    assert "eta" in m and "1" in m


def test_missing_scene_fails(cases):
    df = evaluate(cases, [{"name": "nope", "expect": [{"kind": "exact", "claim": "x"}]}])
    assert df.iloc[0]["verdict"] == "fail" and "no cases" in df.iloc[0]["measured"]


def test_status_and_note_are_reported_and_do_not_change_the_verdict(cases):
    entry = {"kind": "slope", "claim": "W2 converges at eta 0.5", "select":
             {"method": "rk2", "eta": 0.5}, "range": [1.0, 9.0], "status": "not_reproduced",
             "note": "measured: singular at every dx (one neighbour)", "id": "w2-05"}
    df = evaluate(cases, [{"name": "s", "expect": [entry]}])
    r = df.iloc[0]
    assert (r["id"], r["status"], r["verdict"]) == ("w2-05", "not_reproduced", "fail")
    assert r["note"].startswith("measured")
    assert list(df.columns) == ["scene", "id", "claim", "kind", "expected", "measured",
                                "verdict", "status", "note"]


def test_check_reads_a_results_folder_and_formats_a_report(cases, tmp_path):
    cases.to_parquet(tmp_path / "cases.parquet", index=False)
    manifest = {"study": "synthetic", "scenes": [
        {"name": "s", "expect": [
            {"kind": "exact", "claim": "W2 is exact", "select": {"method": "rk2",
                                                                  "eta": [1.0, 2.0]}},
            {"kind": "exact", "claim": "kgc is exact", "select": {"method": "kgc"},
             "id": "kgc-exact", "status": "partial", "note": "it is not"}]},
        {"name": "t", "expect": []}]}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    df = check(tmp_path)
    assert list(df["verdict"]) == ["pass", "fail"]
    assert list(df["id"]) == ["s.0", "kgc-exact"]
    text = format_check(df)
    assert re.search(r"^PASS\s+s / s\.0", text, re.M)
    assert re.search(r"^FAIL\s+s / kgc-exact\s+\[exact, recorded as partial\]", text, re.M)
    assert "note" in text and "it is not" in text
    assert text.splitlines()[-1].startswith("2 claims: 1 pass, 1 fail")


def test_check_without_a_manifest_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="manifest.json"):
        check(tmp_path)


def test_format_check_of_nothing():
    assert "No claims" in format_check(evaluate(pd.DataFrame(), []))


# ------------------------------------------------------------------ validation


def _docstring_examples():
    doc = claims.__doc__
    block = doc[doc.index("Examples (one per kind)::"):]
    return tomllib.loads(textwrap_dedent(block.split("::", 1)[1]))["scenes"]


def textwrap_dedent(s):
    import textwrap

    return textwrap.dedent(s).replace("[[scenes.expect]]", "[[scenes]]")


def test_docstring_examples_cover_every_kind_and_validate():
    examples = _docstring_examples()
    assert {e["kind"] for e in examples} == set(claims.KINDS)
    for j, e in enumerate(examples):
        n = validate_expectation(e, f"scenes[0].expect[{j}]")
        assert validate_expectation(n, "again") == n  # idempotent: config stores n


def test_docstring_examples_run_on_matching_data(cases):
    # the examples are written for the paper; on this synthetic data only their
    # plumbing is tested: each returns a verdict without raising
    df = evaluate(cases, [{"name": "s", "expect": _docstring_examples()}])
    assert set(df["verdict"]) <= {"pass", "fail"} and len(df) == len(claims.KINDS)


def test_defaults_are_filled_in():
    n = validate_expectation({"kind": "slope", "claim": "c", "range": [1, 2]}, "k")
    assert n == {"kind": "slope", "claim": "c", "status": "reproduced", "note": "",
                 "column": "rmse", "range": [1.0, 2.0], "use": "fit", "ci": False}
    assert validate_expectation({"kind": "max_rmse", "claim": "c", "max": 1, "dx": 0.1},
                                "k")["dx"] == [0.1, 0.1]
    assert validate_expectation({"kind": "compare", "claim": "c", "a": {}, "b": {},
                                 "quantity": "rmse"}, "k")["margin"] == 1.0


K = "scenes[1].expect[0]"


@pytest.mark.parametrize("entry, key, match", [
    ({"kind": "slop", "claim": "c"}, f"{K}.kind", "did you mean 'slope'"),
    ({"claim": "c"}, K, "missing kind"),
    ({"kind": "slope", "range": [1, 2]}, K, "missing claim"),
    ({"kind": "slope", "claim": "c", "rnage": [1, 2]}, f"{K}.rnage", "did you mean 'range'"),
    ({"kind": "slope", "claim": "c"}, K, "needs 'range'"),
    ({"kind": "slope", "claim": "c", "range": 2}, f"{K}.range", r"expected \[lo, hi\]"),
    ({"kind": "slope", "claim": "c", "range": [3, 2]}, f"{K}.range", "lo <= hi"),
    ({"kind": "slope", "claim": "c", "range": [1, "x"]}, f"{K}.range[1]", "number"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "dx": 0.1}, f"{K}.dx", "uses every dx"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "select": {"methd": "kgc"}},
     f"{K}.select.methd", "did you mean 'method'"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "select": {"eta": []}},
     f"{K}.select.eta", "non-empty"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "select": {"eta": {"a": 1}}},
     f"{K}.select.eta", "string or a number"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "column": "rmes"}, f"{K}.column",
     "did you mean 'rmse'"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "ci": "yes"}, f"{K}.ci", "true or false"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "status": "done"}, f"{K}.status",
     "reproduced"),
    ({"kind": "slope", "claim": "c", "range": [1, 2], "status": "partial"}, f"{K}.note",
     "needs a note"),
    ({"kind": "max_rmse", "claim": "c"}, K, "needs 'max'"),
    ({"kind": "max_rmse", "claim": "c", "max": True}, f"{K}.max", "number"),
    ({"kind": "max_rmse", "claim": "c", "max": 1, "dx": "finer"}, f"{K}.dx", "finest"),
    ({"kind": "max_rmse", "claim": "c", "max": 1, "dx": -0.1}, f"{K}.dx", "positive"),
    ({"kind": "agree", "claim": "c"}, K, "factor .* or slope_tol"),
    ({"kind": "agree", "claim": "c", "factor": 2, "across": "etta"}, f"{K}.across",
     "did you mean 'eta'"),
    ({"kind": "singular", "claim": "c", "expected": "no"}, f"{K}.expected", "true or false"),
    ({"kind": "compare", "claim": "c", "a": {}}, K, "needs 'b'"),
    ({"kind": "compare", "claim": "c", "a": {}, "b": {}, "by": ["etta"]}, f"{K}.by[0]",
     "did you mean 'eta'"),
    ({"kind": "compare", "claim": "c", "a": {}, "b": {}, "quantity": "rmse", "margin": 0},
     f"{K}.margin", "factor"),
    ({"kind": "best", "claim": "c", "expected": 3, "dx": "finest"}, f"{K}.dx",
     "uses every dx"),
    ({"kind": "best", "claim": "c"}, K, "needs 'expected'"),
    ("slope", K, "expected a table"),
])
def test_validation_errors_name_the_key(entry, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        validate_expectation(entry, K)
    assert err.value.key == key
    assert str(err.value).startswith(key + ":")


# ------------------------------------------------------------------ layout parameters


def test_layout_parameters_select_by_name_from_the_layout_params_column():
    # tables of schema 2 hold jitter inside the JSON column layout_params; a claim still
    # names it: jitter 0.1 has 1x the error of kgc's nodes, jitter 0.25 has 2x
    rows = []
    for jitter, coef in ((0.1, 1.0), (0.25, 2.0)):
        for r in _rows("j", "power(p=2)", "kgc", 2.0, coef * DX ** 2):
            del r["jitter"], r["ratio"]
            r.update(layout="jittered", layout_params=json.dumps({"base": "nodes",
                                                                  "jitter": jitter}))
            rows.append(r)
    cases = pd.DataFrame(rows)
    # at the coarsest dx jitter 0.1 has rmse coef DX^2 = 0.01 and jitter 0.25 twice that:
    # a bound halfway between (0.015) separates the two selections
    m = passes(cases, "j", kind="max_rmse", select={"jitter": 0.1}, dx="coarsest", max=0.015)
    assert "jitter" not in m  # one series selected: nothing varies
    fails(cases, "j", kind="max_rmse", select={"jitter": 0.25}, dx="coarsest", max=0.015)
    # the two jitters' rmse differ by a factor 2 up to the rounding of the ratio the check
    # forms (an ulp or so; 1e-9 is far above that and far below any real difference),
    # grouped by the parameter's name: factor 2 agrees, 1.9 does not
    m = passes(cases, "j", kind="agree", across="jitter", factor=2.0 + 1e-9)
    assert "max ratio 2" in m
    fails(cases, "j", kind="agree", across="jitter", factor=1.9)
    m = fails(cases, "j", kind="slope", select={"jitter": 0.3}, range=[1, 3])
    assert "jitter in: 0.1, 0.25" in m
    assert "jitter" in claims.SELECT_KEYS and "layout_params" not in claims.SELECT_KEYS
