"""Observed order, fit windows, Pareto fronts and the cheapest table, on synthetic tables.

Every table here is built by hand with a known answer; nothing runs the engine.
"""
import json
import math

import numpy as np
import pandas as pd
import pytest

from sphconv.analysis.cheapest import cheapest_table
from sphconv.analysis.slopes import MIN_FIT_POINTS, analyse, fit_points, slopes, write_slopes
from sphconv.analysis.stats import fit_loglog, t_quantile
from sphconv.analysis.write import write_analysis
from sphconv.results.schema import ERROR_COLUMNS
from sphconv.statuses import ROUNDOFF_FACTOR, worst_status
from sphconv.results.store import read_cases

DX = 0.1 * 0.5 ** np.arange(10)  # the paper's ladder: 0.1 halved nine times


def rows(values, *, method="kgc", eta=1.0, dx=DX, floor=None, status=None, seed=0,
         scene="s", function="power(p=2)", time=None, message=""):
    """Case rows of one series: ``values[k]`` is the rmse at ``dx[k]``."""
    out = []
    for k, (d, v) in enumerate(zip(dx, values)):
        out.append({
            "scene": scene, "function": function, "method": method, "kernel": "cubic_spline",
            "kappa": 2.0, "eta": eta, "layout": "nodes", "jitter": 0.0, "ratio": math.nan,
            "volumes": "dx", "a": 0.0, "b": 2.0, "cond_limit": 1e12, "seed": seed,
            "dx": float(d), "n_particles": int(round(2.0 / d)) + 1, "h": eta * d,
            "rmse": v, "rmse_finite": v, "rmse_interior": v, "rmse_face": v,
            "rmse_edge_corner": v, "max_error": 2 * v, "l1": v / 2,
            "roundoff_floor": 1e-16 / d if floor is None else floor[k],
            "status": "ok" if status is None else status[k], "message": message,
            "time_s": (1e-6 / d) if time is None else time[k],
            "time_min_s": 0.9e-6 / d, "time_max_s": 1.1e-6 / d,
        })
    return out


def one(df):
    assert len(df) == 1
    return df.iloc[0]


# ------------------------------------------------------------------ statistics


@pytest.mark.parametrize("df, expected", [
    (1, 12.7062), (2, 4.3027), (3, 3.1824), (5, 2.5706), (10, 2.2281), (30, 2.0423),
    (1e7, 1.9600)])
def test_t_quantile_matches_the_printed_table(df, expected):
    # printed t tables give four decimals, so agreeing to 1e-4 is all they can tell
    assert t_quantile(0.975, df) == pytest.approx(expected, abs=1e-4)


def test_t_quantile_is_antisymmetric_and_monotone():
    assert t_quantile(0.025, 4) == pytest.approx(-t_quantile(0.975, 4), rel=1e-12)
    assert t_quantile(0.995, 3) > t_quantile(0.975, 3) > t_quantile(0.9, 3) > 0
    with pytest.raises(ValueError):
        t_quantile(1.0, 3)


def test_interval_covers_the_true_slope_about_95_percent_of_the_time():
    # 2000 noisy fits: a binomial(2000, 0.95) count has sd 0.5%, so [0.93, 0.97] is
    # four sd wide on each side; a z instead of a t quantile (5 points, 3 dof) would
    # give about 0.86 and fail
    rng = np.random.default_rng(1)
    x = DX[:5]
    hits = 0
    for _ in range(2000):
        y = 3.0 * x ** 2 * np.exp(rng.normal(0.0, 0.1, x.size))
        f = fit_loglog(x, y)
        hits += f["ci_low"] <= 2.0 <= f["ci_high"]
    assert 0.93 <= hits / 2000 <= 0.97


def test_fit_needs_two_points_and_three_for_an_interval():
    assert math.isnan(fit_loglog([0.1], [1.0])["slope"])
    two = fit_loglog([0.1, 0.05], [1e-2, 2.5e-3])
    assert two["slope"] == pytest.approx(2.0, rel=1e-12) and math.isnan(two["ci_low"])


# ------------------------------------------------------------------ slopes


def test_exact_power_law_gives_its_order_with_a_tiny_error():
    s = one(slopes(pd.DataFrame(rows(3.0 * DX ** 2))))
    # exact data: only float rounding of the logs (~1e-16 relative) disturbs the fit
    assert s["slope"] == pytest.approx(2.0, abs=1e-10)
    assert s["stderr"] < 1e-10
    assert s["ci_low"] <= 2.0 <= s["ci_high"]
    assert math.exp(s["intercept"]) == pytest.approx(3.0, rel=1e-9)
    assert s["n_points"] == DX.size and s["reason"] == ""
    assert s["dx_min"] == DX.min() and s["dx_max"] == DX.max()
    assert json.loads(s["local_slopes"]) == pytest.approx([2.0] * (DX.size - 1), abs=1e-9)


def test_noisy_power_law_interval_covers_the_order():
    rng = np.random.default_rng(7)
    v = 3.0 * DX ** 2 * np.exp(rng.normal(0.0, 0.05, DX.size))
    s = one(slopes(pd.DataFrame(rows(v))))
    assert s["ci_low"] <= 2.0 <= s["ci_high"]
    # 5% noise over three decades of dx: the slope's standard error is about 0.01
    assert 0.0 < s["stderr"] < 0.05


def test_round_off_points_are_left_out_and_the_slope_survives():
    dx = 0.1 * 0.5 ** np.arange(14)
    floor = 1e-13 / dx               # round-off floor grows like 1/dx
    v = dx ** 2 + 2.0 * floor        # truncation plus round-off at twice the floor
    s = one(slopes(pd.DataFrame(rows(v, dx=dx, floor=floor))))
    pts = fit_points(pd.DataFrame(rows(v, dx=dx, floor=floor))).sort_values("dx")
    within = v <= ROUNDOFF_FACTOR * floor
    assert within.sum() >= 2
    by_dx = dict(zip(pts["dx"], pts["mark"]))
    assert all(by_dx[d] == "roundoff" for d in dx[within])
    assert s["n_roundoff"] >= within.sum()
    # the points left in the window are at most a few percent round-off: 0.03 in slope
    assert s["slope"] == pytest.approx(2.0, abs=0.03)
    # ... whereas the full-range fit is visibly bent by the round-off tail
    assert abs(s["slope_all"] - 2.0) > 0.1


def test_point_bent_by_round_off_next_to_the_floor_is_left_out():
    v = DX ** 2
    v[7] *= 1.5                      # local slope 2 - log2(1.5) = 1.42, far outside 0.25
    floor = np.full(DX.size, 1e-30)
    floor[8:] = v[8:]                # the two finest levels sit on the floor
    cases = pd.DataFrame(rows(v, floor=floor))
    marks = list(fit_points(cases).sort_values("dx", ascending=False)["mark"])
    assert marks == ["used"] * 7 + ["roundoff"] * 3
    assert one(slopes(cases))["slope"] == pytest.approx(2.0, abs=1e-10)


def test_bent_fine_end_without_round_off_is_kept():
    # the same bend with no round-off in sight is asymptotic behaviour: it stays in
    v = DX ** 2
    v[9] *= 1.5
    s = one(slopes(pd.DataFrame(rows(v))))
    assert s["n_points"] == DX.size and s["slope"] < 2.0


def test_every_point_finer_than_the_first_round_off_point_is_round_off():
    v = DX ** 2
    v[6] = 1e-16  # one level at the floor; the finer levels stay above it
    floor = np.full(DX.size, 1e-16)
    pts = fit_points(pd.DataFrame(rows(v, floor=floor))).sort_values("dx", ascending=False)
    assert list(pts["mark"])[6:] == ["roundoff"] * 4


def test_preasymptotic_coarse_levels_are_dropped():
    # slope 1 on the coarsest four levels, then exactly slope 2 (continuous at dx[3])
    v = np.where(np.arange(DX.size) <= 3, DX * DX[3], DX ** 2)
    pts = fit_points(pd.DataFrame(rows(v))).sort_values("dx", ascending=False)
    assert list(pts["mark"])[:3] == ["preasymptotic"] * 3
    assert set(list(pts["mark"])[3:]) == {"used"}
    s = one(slopes(pd.DataFrame(rows(v))))
    assert s["slope"] == pytest.approx(2.0, abs=1e-10)  # the rest is an exact power law
    assert s["n_preasymptotic"] == 3 and s["dx_max"] == DX[3]
    assert s["slope_all"] < 1.9  # the full range mixes in the slope-1 start


def test_noise_within_tolerance_does_not_trim():
    # local slopes wobbling by +-0.1 around 2 are within the 0.25 tolerance: keep all
    v = DX ** 2 * np.exp(0.05 * (-1.0) ** np.arange(DX.size) * np.log(2))
    s = one(slopes(pd.DataFrame(rows(v))))
    assert s["n_preasymptotic"] == 0 and s["n_points"] == DX.size


def test_trimming_keeps_at_least_three_points():
    v = DX ** np.linspace(0.5, 3.0, DX.size)  # local slope drifts everywhere
    s = one(slopes(pd.DataFrame(rows(v))))
    assert s["n_points"] >= MIN_FIT_POINTS


def test_singular_case_gives_no_slope_and_a_reason():
    v = DX ** 2
    v[0] = math.nan
    status = ["singular"] + ["ok"] * (DX.size - 1)
    cases = pd.DataFrame(rows(v, status=status))
    s = one(slopes(cases))
    assert math.isnan(s["slope"]) and math.isnan(s["slope_all"])
    assert s["reason"].startswith("singular") and "0.1" in s["reason"]
    marks = fit_points(cases).set_index("dx")["mark"]
    assert marks[DX[0]] == "singular" and set(marks[DX[1:]]) == {"no_fit"}


@pytest.mark.parametrize("bad", ["nonfinite", "failed"])
def test_nonfinite_and_failed_cases_give_no_slope(bad):
    v = DX ** 2
    v[4] = math.nan
    status = ["ok"] * DX.size
    status[4] = bad
    s = one(slopes(pd.DataFrame(rows(v, status=status, message="boom"))))
    assert math.isnan(s["slope"]) and s["reason"].startswith(bad)
    if bad == "failed":
        assert "boom" in s["reason"]


def test_series_entirely_in_round_off_says_round_off():
    floor = 1e-15 / DX
    cases = pd.DataFrame(rows(2.0 * floor, floor=floor, status=["roundoff"] * DX.size))
    s = one(slopes(cases))
    assert math.isnan(s["slope"]) and s["reason"] == "round-off"
    assert s["n_roundoff"] == DX.size


def test_seeds_are_aggregated_by_geometric_mean():
    base = 3.0 * DX ** 2
    cases = pd.DataFrame(rows(base * 2.0, seed=0) + rows(base / 2.0, seed=1))
    pts = fit_points(cases).sort_values("dx", ascending=False)
    assert np.allclose(pts["value"], base, rtol=1e-12)
    assert np.allclose(pts["value_min"], base / 2) and np.allclose(pts["value_max"], base * 2)
    assert set(pts["seeds"]) == {2}
    assert one(slopes(cases))["slope"] == pytest.approx(2.0, abs=1e-10)


def test_one_singular_seed_makes_the_point_singular():
    v = 3.0 * DX ** 2
    bad = v.copy()
    bad[2] = math.nan
    status = ["ok"] * DX.size
    status[2] = "singular"
    cases = pd.DataFrame(rows(v, seed=0) + rows(bad, seed=1, status=status))
    assert math.isnan(one(slopes(cases))["slope"])


def test_series_split_by_every_key_and_nan_keys_group_together():
    cases = pd.DataFrame(rows(DX ** 2, eta=1.0) + rows(DX ** 3, eta=2.0)
                         + rows(DX ** 1, method="sph"))
    s = slopes(cases).set_index(["method", "eta"])["slope"]
    assert s[("kgc", 1.0)] == pytest.approx(2.0) and s[("kgc", 2.0)] == pytest.approx(3.0)
    assert s[("sph", 1.0)] == pytest.approx(1.0)
    assert len(s) == 3  # ratio is NaN in every row and must not split or drop series


def test_analyse_covers_every_error_column():
    points, sl = analyse(pd.DataFrame(rows(DX ** 2)))
    assert set(sl["column"]) == set(ERROR_COLUMNS)
    assert set(points["column"]) == set(ERROR_COLUMNS)


# ------------------------------------------------------------------ work precision


def test_pareto_front_on_a_constructed_set():
    # (time, rmse): A, B, D trade time for accuracy; C is beaten by B (faster and
    # more accurate); E is as fast as B but less accurate; F would dominate but is
    # singular and so never on the front
    pts = {"A": (1.0, 10.0), "B": (2.0, 5.0), "C": (3.0, 6.0), "D": (4.0, 1.0),
           "E": (2.0, 7.0), "F": (0.5, 0.1)}
    cases = []
    for _i, (name, (t, v)) in enumerate(pts.items()):
        cases += rows([v], method=name, dx=[0.1], time=[t],
                      status=["singular" if name == "F" else "ok"])
    wp = fit_points(pd.DataFrame(cases)).set_index("method")
    assert set(wp.index[wp["on_front"]]) == {"A", "B", "D"}


def test_pareto_front_is_per_scene():
    cases = (rows([1.0], method="kgc", dx=[0.1], time=[1.0], scene="s1")
             + rows([0.1], method="rk2", dx=[0.1], time=[0.5], scene="s2"))
    wp = fit_points(pd.DataFrame(cases))
    assert wp["on_front"].all()  # each is alone in its scene


def test_cheapest_table_picks_the_fastest_point_reaching_each_target():
    # kgc: second order, cheap per level; rk2: fourth order, 3x the cost per level
    cases = pd.DataFrame(rows(0.5 * DX ** 2, method="kgc", time=1e-6 / DX)
                         + rows(0.5 * DX ** 4, method="rk2", time=3e-6 / DX))
    md = cheapest_table(cases, targets=[1e-2, 1e-4, 1e-8, 1e-30])
    lines = {ln.split("|")[3].strip(): ln for ln in md.splitlines()[2:]}
    # 1e-2: both reach it at dx = 0.1; kgc costs 1e-5 s there, rk2 3e-5 s
    assert "| kgc |" in lines["1e-02"] and "| 0.1 |" in lines["1e-02"]
    # 1e-4: kgc needs dx = 0.00625 (1.6e-4 s), rk2 already has 5e-5 at dx = 0.1 (3e-5 s)
    assert "| rk2 |" in lines["1e-04"] and "| 0.1 |" in lines["1e-04"]
    # 1e-8: kgc never gets there on this ladder, rk2 does at dx = 0.00625
    assert "| rk2 |" in lines["1e-08"] and "| 0.00625 |" in lines["1e-08"]
    assert "not reached" in lines["1e-30"]
    assert md.splitlines()[0].startswith("| scene |")


def test_cheapest_table_ignores_singular_points():
    cases = pd.DataFrame(rows([1e-9], method="bad", dx=[0.1], time=[1e-9],
                              status=["singular"])
                         + rows([1e-3], method="kgc", dx=[0.1], time=[1.0]))
    md = cheapest_table(cases, targets=[1e-2])
    assert "| kgc |" in md and "bad" not in md


# ------------------------------------------------------------------ writing


def test_write_slopes_round_trips(tmp_path):
    cases = pd.DataFrame(rows(DX ** 2) + rows(DX ** 4, method="rk2"))
    cases.to_parquet(tmp_path / "cases.parquet", index=False)
    paths = write_slopes(tmp_path)
    assert {p.name for p in paths} == {"slopes.parquet", "slopes.csv", "points.parquet",
                                       "points.csv"}
    back = pd.read_parquet(tmp_path / "slopes.parquet")
    csv = pd.read_csv(tmp_path / "slopes.csv")
    rmse = back[back["column"] == "rmse"].set_index("method")["slope"]
    assert rmse["kgc"] == pytest.approx(2.0) and rmse["rk2"] == pytest.approx(4.0)
    assert len(csv) == len(back)
    written = write_analysis(tmp_path)
    assert (tmp_path / "cheapest.md").read_text().startswith("| scene |")
    assert tmp_path / "cheapest.md" in written


def test_read_cases_falls_back_to_csv(tmp_path):
    pd.DataFrame(rows(DX ** 2)).to_csv(tmp_path / "cases.csv", index=False)
    assert one(slopes(read_cases(tmp_path)))["slope"] == pytest.approx(2.0)


@pytest.mark.parametrize("seed_statuses,point", [
    (("ok", "roundoff"), "ok"),           # one seed above the floor: not round-off
    (("roundoff", "roundoff"), "roundoff"),
    (("fallback", "roundoff"), "fallback"),
    (("ok", "failed"), "failed"),
])
def test_a_point_takes_the_worst_status_of_its_seeds_in_the_one_order(seed_statuses, point):
    v = 1e-3 * (DX / DX[0]) ** 2
    cases = pd.DataFrame(rows(v, seed=0, status=[seed_statuses[0]] * DX.size)
                         + rows(v, seed=1, status=[seed_statuses[1]] * DX.size))
    pts = fit_points(cases)
    assert set(pts["status"]) == {point}
    assert worst_status(seed_statuses) == point  # the same order as sphconv.statuses


def test_layout_params_split_series_and_read_in_the_cheapest_table():
    jit = [{**r, "layout": "jittered", "layout_params": p}
           for p, scale in (('{"base": "nodes", "jitter": 0.1}', 1.0),
                            ('{"base": "nodes", "jitter": 0.45}', 3.0))
           for r in rows(scale * DX ** 2, time=1e-6 * scale / DX)]
    cases = pd.DataFrame(jit)
    sl = slopes(cases)
    assert len(sl) == 2 and set(sl["layout_params"]) == {'{"base": "nodes", "jitter": 0.1}',
                                                        '{"base": "nodes", "jitter": 0.45}'}
    assert "base=nodes, jitter=0.1" in cheapest_table(cases, targets=[1e-2])
