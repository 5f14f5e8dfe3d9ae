"""The claim kind ``cheapest`` (sphconv/claims/cheapest.py) on synthetic cases tables
with known answers: which method (or eta) reaches an error target at the least time.

Nothing runs the engine; every time and error below is chosen by hand.
"""
import math

import pandas as pd
import pytest

from sphconv.claims import evaluate, validate_expectation
from sphconv.errors import ConfigError

DX = (0.1, 0.05, 0.025, 0.0125)


def _case(method, eta, dx, err, time, *, function="mono", status="ok", seed=0,
          spread=0.01, unstable=False):
    """One case row; its timing samples lie within +-spread (relative) of time."""
    return {"scene": "w", "function": function, "function_name": "mono", "method": method,
            "kernel": "cubic_spline", "kappa": 2.0, "eta": eta, "layout": "nodes",
            "volumes": "uniform", "a": 0.0, "b": 2.0, "cond_limit": 1e12,
            "singular": "nan", "seed": seed, "dx": dx, "n_particles": int(round(2 / dx)) + 1,
            "h": eta * dx, "rmse": err, "rmse_interior": err / 10, "max_error": 2 * err,
            "l1": err / 2, "roundoff_floor": 1e-16, "status": status, "message": "",
            "n_singular": 0, "time_s": time, "time_min_s": time * (1 - spread),
            "time_max_s": time * (1 + spread), "time_unstable": unstable}


def _series(method, eta, errs, times, **kw):
    return [_case(method, eta, d, e, t, **kw) for d, e, t in zip(DX, errs, times)]


def _base():
    """kgc: cheap and second order; rk2: three times the cost, fourth order (so it wins
    the small targets); kgc at eta 2: a little more accurate and slower than eta 1."""
    rows = []
    rows += _series("kgc", 1.0, [1e-2, 2.5e-3, 6e-4, 1.5e-4], [1e-4, 4e-4, 1.6e-3, 6.4e-3])
    rows += _series("kgc", 2.0, [8e-3, 2e-3, 5e-4, 1.2e-4], [2e-4, 8e-4, 3.2e-3, 1.28e-2])
    rows += _series("rk2", 1.0, [1e-3, 6e-5, 4e-6, 2.5e-7], [3e-4, 1.2e-3, 4.8e-3, 1.9e-2])
    return rows


def _run(rows, **entry):
    entry.setdefault("claim", "a claim")
    entry.setdefault("kind", "cheapest")
    df = evaluate(pd.DataFrame(rows), [{"name": "w", "expect": [entry]}])
    assert len(df) == 1
    return df.iloc[0]


def passes(rows, **entry):
    r = _run(rows, **entry)
    assert r["verdict"] == "pass", r["measured"]
    return r["measured"]


def fails(rows, **entry):
    r = _run(rows, **entry)
    assert r["verdict"] == "fail", r["measured"]
    return r["measured"]


def test_the_fastest_point_reaching_the_target_wins():
    rows = _base()
    # 5e-3: kgc eta=1 at dx 0.05 (4e-4 s) beats kgc eta=2 (8e-4) and rk2 at 0.1 (3e-4 s,
    # err 1e-3 <= 5e-3): rk2 is the fastest
    m = passes(rows, target=5e-3, expected="rk2")
    assert "cheapest method = rk2: rk2 eta=1 dx=0.1 N=21 time 300 us (rmse 0.001)" in m
    assert "runner-up method = kgc: kgc eta=1 dx=0.05 N=41 time 400 us" in m
    fails(rows, target=5e-3, expected="kgc")
    # 1.1e-3: rk2 at dx 0.1 (1e-3) before kgc eta 1 at dx 0.025 (6e-4, 1.6e-3 s).  (No
    # target equals an error here: the seed aggregate exp(mean log) may round across it.)
    passes(rows, target=1.1e-3, expected=["rk2", "cgck"])
    # across eta, kgc only: eta 2 reaches 2.2e-3 at dx 0.05 (8e-4 s), eta 1 only at 0.025
    m = passes(rows, target=2.2e-3, across="eta", expected=2.0, select={"method": "kgc"})
    assert "cheapest eta = 2: kgc eta=2 dx=0.05" in m and "runner-up eta = 1" in m


def test_a_target_nobody_reaches_fails_with_the_smallest_error_reached():
    m = fails(_base(), target=1e-7, expected="rk2")
    assert "no point reaches rmse <= 1e-07; the smallest reached is 2.5e-07" in m
    assert "rk2 eta=1 dx=0.0125" in m


def test_no_other_value_reaching_it_is_said():
    m = passes(_base(), target=1e-5, expected="rk2")
    assert "no other method reaches it" in m and "2 of 12 points reach it" in m


def test_broken_statuses_never_count():
    rows = _base()
    for status in ("singular", "nonfinite", "failed", "overflow"):
        fast = _series("rk1", 1.0, [1e-9] * 4, [1e-6] * 4, status=status)
        m = passes(rows + fast, target=5e-3, expected="rk2")
        assert "rk1" not in m
    # fallback and roundoff are not broken: they count
    fast = _series("rk1", 1.0, [1e-9] * 4, [1e-6] * 4, status="fallback")
    passes(rows + fast, target=5e-3, expected="rk1")
    m = fails(_series("rk1", 1.0, [1e-9] * 4, [1e-6] * 4, status="failed"), target=1.0,
              expected="rk1")
    assert "no point with a finite rmse and time (4 failed)" in m


def test_seeds_are_aggregated_before_ranking():
    # two seeds of rk1 at dx 0.1: errors 1e-4 and 1e-2 (geometric mean 1e-3), so rk1
    # reaches 2e-3 but not 5e-4 there; its time is the median of the two (1e-5, 3e-5)
    rows = _base() + [_case("rk1", 1.0, 0.1, 1e-4, 1e-5, seed=0),
                      _case("rk1", 1.0, 0.1, 1e-2, 3e-5, seed=1)]
    m = passes(rows, target=2e-3, expected="rk1")
    assert "time 20 us (rmse 0.001)" in m
    passes(rows, target=5e-4, expected="rk2")


def test_the_ranking_is_marked_unreliable_as_cheapest_md_does():
    rows = _base()
    assert "unreliable" not in passes(rows, target=5e-3, expected="rk2")
    # winner's timing unstable
    unstable = [dict(r, time_unstable=True) if r["method"] == "rk2" else r for r in rows]
    m = passes(unstable, target=5e-3, expected="rk2")
    assert "ranking unreliable: the winner's timing is unstable" in m
    # the runner-up's fastest sample (4e-4 * 0.7) is below the winner's slowest (3e-4 * 1.1)
    wide = [dict(r, time_min_s=r["time_s"] * 0.7) if r["method"] == "kgc" else r
            for r in rows]
    m = passes(wide, target=5e-3, expected="rk2")
    assert "the runner-up's fastest sample is no slower than the winner's slowest" in m


def test_each_function_is_judged_alone():
    other = [dict(r, function="cubic") for r in _base() if r["method"] == "kgc"]
    m = fails(_base() + other, target=5e-3, expected="rk2")
    assert "cubic: cheapest method = kgc" in m and "mono: cheapest method = rk2" in m
    passes(_base() + other, target=5e-3, expected=["rk2", "kgc"])
    passes(_base() + other, target=5e-3, expected="rk2", select={"function": "mono"})


def test_quantity_or_column_names_the_error_column():
    rows = _base()
    # rmse <= 1.3e-4: rk2 at dx 0.05 (1.2e-3 s), kgc only at eta 2, dx 0.0125;
    # rmse_interior (rmse / 10) <= 1.3e-4: rk2 already at dx 0.1, kgc eta 1 at dx 0.025
    m = passes(rows, target=1.3e-4, expected="rk2")
    assert "rk2 eta=1 dx=0.05" in m and "runner-up method = kgc: kgc eta=2 dx=0.0125" in m
    for key in ("quantity", "column"):
        m = passes(rows, target=1.3e-4, expected="rk2", **{key: "rmse_interior"})
        assert "rk2 eta=1 dx=0.1 " in m and "runner-up method = kgc: kgc eta=1 dx=0.025" in m
        assert "(rmse_interior 0.0001)" in m


def test_a_selection_matching_nothing_fails_and_says_what_exists():
    m = fails(_base(), target=1e-3, expected="rk2", select={"method": "rk3"})
    assert "no rows with method = rk3" in m and "kgc, rk2" in m


def test_validation_normalises_and_is_idempotent():
    n = validate_expectation({"kind": "cheapest", "claim": "c", "target": 1e-6,
                              "expected": "rk1", "quantity": "rmse_interior"}, "k")
    assert n == {"kind": "cheapest", "claim": "c", "status": "reproduced", "note": "",
                 "column": "rmse_interior", "across": "method", "expected": "rk1",
                 "target": 1e-6}
    assert validate_expectation(n, "again") == n
    n = validate_expectation({"kind": "cheapest", "claim": "c", "target": 1,
                              "expected": [1.0, 2], "across": "eta"}, "k")
    assert n["column"] == "rmse" and n["expected"] == [1.0, 2] and n["target"] == 1.0


K = "scenes[0].expect[2]"


@pytest.mark.parametrize("entry, key, match", [
    ({"expected": "rk1"}, K, "needs 'target'"),
    ({"target": 1e-6}, K, "needs 'expected'"),
    ({"target": 0.0, "expected": "rk1"}, f"{K}.target", "positive"),
    ({"target": "small", "expected": "rk1"}, f"{K}.target", "number"),
    ({"target": math.inf, "expected": "rk1"}, f"{K}.target", "finite"),
    ({"target": 1e-6, "expected": []}, f"{K}.expected", "non-empty"),
    ({"target": 1e-6, "expected": [{"a": 1}]}, f"{K}.expected[0]", "string or a number"),
    ({"target": 1e-6, "expected": "rk1", "quantity": "time_s"}, f"{K}.quantity",
     "error column"),
    ({"target": 1e-6, "expected": "rk1", "quantity": "rmse", "column": "l1"},
     f"{K}.quantity", "name two error columns"),
    ({"target": 1e-6, "expected": "rk1", "across": "methd"}, f"{K}.across",
     "did you mean 'method'"),
    ({"target": 1e-6, "expected": "rk1", "dx": "finest"}, f"{K}.dx", "uses every dx"),
])
def test_validation_errors_name_the_key(entry, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        validate_expectation({"kind": "cheapest", "claim": "c", **entry}, K)
    assert err.value.key == key
