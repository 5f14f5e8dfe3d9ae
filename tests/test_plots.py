"""Figures from a synthetic finished run: every figure a scene asks for is written.

The run (cases.parquet + manifest.json) is built by hand in tmp_path; nothing runs
the engine.  Drawing is checked by its output files, the validators by their errors.
"""
import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from sphconv.errors import ConfigError, UserError
from sphconv.plots.draw import FIGURES, plot_results
from sphconv.plots.figures import (FAIL_COLOUR, METHOD_STYLES, method_style, validate_figure,
                                  validate_figures)

DX = 0.1 * 0.5 ** np.arange(6)


def _rows(scene, method, eta, values, status=None, floor=None):
    out = []
    for k, (d, v) in enumerate(zip(DX, values)):
        out.append({
            "scene": scene, "function": "power(p=2)", "method": method,
            "kernel": "cubic_spline", "kappa": 2.0, "eta": eta, "layout": "nodes",
            "jitter": 0.0, "ratio": math.nan, "volumes": "dx", "a": 0.0, "b": 2.0,
            "cond_limit": 1e12, "singular": "nan", "seed": 0, "dx": float(d),
            "n_particles": int(round(2 / d)) + 1, "h": eta * d,
            "rmse": v, "rmse_finite": v, "rmse_interior": v / 3 if d < 0.05 else math.nan,
            "max_error": 2 * v, "l1": v / 2,
            "roundoff_floor": 1e-15 / (eta * d) if floor is None else floor[k],
            "status": "ok" if status is None else status[k], "message": "",
            "time_s": 1e-6 * eta / d, "time_min_s": 0.8e-6 * eta / d,
            "time_max_s": 1.3e-6 * eta / d,
        })
    return out


def _write_run(root):
    """A finished run: scene 'fig2' asks for four figures, 'extra' for none (default)."""
    floor = 1e-15 / DX
    rows = (
        _rows("fig2", "kgc", 1.0, DX ** 2)
        + _rows("fig2", "rk1", 1.0, 1.1 * DX ** 2)
        + _rows("fig2", "rk2", 1.0, 3 * floor, status=["roundoff"] * DX.size, floor=floor)
        + _rows("fig2", "rk2", 0.5, [math.nan] * DX.size, status=["singular"] * DX.size)
        + _rows("fig2", "kgc", 2.0, np.where(DX > 0.03, DX, 0.3 * DX ** 2))  # preasymptotic
        + _rows("fig2", "cgck", 1.0, DX ** 2, status=["fallback"] + ["ok"] * (DX.size - 1))
        + _rows("extra", "cgck", 1.0, DX ** 2)
    )
    pd.DataFrame(rows).to_parquet(root / "cases.parquet", index=False)
    manifest = {"study": "synthetic", "scenes": [
        {"name": "fig2", "title": "Figure 2",
         "figures": ["rmse_dx", {"kind": "rmse_time"},
                     {"kind": "rmse_dx", "y": "rmse_interior", "title": "Interior"},
                     "time_n"], "expect": []},
        {"name": "extra", "title": "No figures given", "expect": []},
    ]}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


@pytest.fixture(scope="module")
def plotted(tmp_path_factory):
    """The run above, plotted once in every format (drawing is the slow part)."""
    root = _write_run(tmp_path_factory.mktemp("run"))
    return root, plot_results(root, formats=("png", "svg", "pdf"))


@pytest.fixture
def run(tmp_path):
    return _write_run(tmp_path)


def test_every_requested_figure_is_written(plotted):
    run, paths = plotted
    names = ["fig2_rmse_dx", "fig2_rmse_time", "fig2_rmse_dx_rmse_interior", "fig2_time_n",
             "extra_rmse_dx"]
    expected = {run / "figures" / f"{n}.{fmt}" for n in names for fmt in ("png", "svg", "pdf")}
    assert set(paths) == expected and len(paths) == len(expected)
    for p in expected:
        assert p.exists() and p.stat().st_size > 1000  # a real image, not an empty file
    # plotting wrote the analysis tables it reads
    assert (run / "slopes.parquet").exists() and (run / "points.parquet").exists()


def test_png_and_pdf_are_the_default_formats():
    import inspect

    assert inspect.signature(plot_results).parameters["formats"].default == ("png", "pdf")


def test_legend_reports_slopes_and_failures(plotted):
    run, _ = plotted
    svg = (run / "figures" / "fig2_rmse_dx.svg").read_text()
    assert "p=2.00" in svg                 # kgc eta=1: an exact power law of order 2
    assert "no slope (singular)" in svg    # rk2 eta=0.5
    assert "exact (round-off)" in svg      # rk2 eta=1
    assert "outside fit window" in svg     # kgc eta=2 has pre-asymptotic points
    assert "round-off floor" in svg
    assert "fallback" in svg               # cgck's coarsest level used the fallback
    assert "Pareto front" in (run / "figures" / "fig2_rmse_time.svg").read_text()
    assert "Interior" in (run / "figures" / "fig2_rmse_dx_rmse_interior.svg").read_text()
    assert "O(N) reference" in (run / "figures" / "fig2_time_n.svg").read_text()


def test_svg_output_is_reproducible(run):
    # fixed hash salt and no date: the same tables give byte-identical files
    a = plot_results(run, formats=("svg",), scenes=["extra"])[0].read_bytes()
    b = plot_results(run, formats=("svg",), scenes=["extra"])[0].read_bytes()
    assert a == b


def test_stale_analysis_tables_are_rewritten(run):
    plot_results(run, formats=("png",), scenes=["extra"])
    slopes = run / "slopes.parquet"
    old = slopes.stat().st_mtime - 100
    os.utime(slopes, (old, old))
    plot_results(run, formats=("png",), scenes=["extra"])
    assert slopes.stat().st_mtime > old


def test_scene_without_manifest_entry_still_gets_the_default_figure(run):
    (run / "manifest.json").write_text(json.dumps({"study": "x", "scenes": []}))
    paths = plot_results(run, formats=("png",))
    assert {p.name for p in paths} == {"fig2_rmse_dx.png", "extra_rmse_dx.png"}


def test_unknown_format_or_scene_is_a_user_error(run):
    with pytest.raises(UserError, match="did you mean 'png'"):
        plot_results(run, formats=("pgn",))
    with pytest.raises(UserError, match="did you mean 'fig2'"):
        plot_results(run, formats=("png",), scenes=["fig3"])


# ------------------------------------------------------------------ styles


def test_method_styles_are_fixed_distinct_and_never_red():
    colours = [c for c, _ in METHOD_STYLES.values()]
    assert len(set(colours)) == len(colours)
    assert FAIL_COLOUR not in colours  # red means failure, nothing else
    assert method_style("kgc") == METHOD_STYLES["kgc"]
    assert method_style("my_method") == method_style("my_method")  # stable fallback


def test_every_registered_method_has_a_style():
    from sphconv.methods import METHODS

    assert set(METHODS) <= set(METHOD_STYLES)


# ------------------------------------------------------------------ validation


def test_validate_figure_normalises_and_is_idempotent():
    spec = validate_figure("rmse_dx", "scenes[0].figures[0]")
    assert spec == {"kind": "rmse_dx", "y": "rmse", "title": None, "name": "rmse_dx",
                    "panels": None}
    assert validate_figure(spec, "k") == spec
    inner = validate_figure({"kind": "rmse_dx", "y": "rmse_interior"}, "k")
    assert inner["name"] == "rmse_dx_rmse_interior"
    assert validate_figure({"kind": "time_n"}, "k")["y"] == "time_s"
    assert set(FIGURES) == {"rmse_dx", "rmse_time", "time_n", "rmse_classes", "error_map",
                            "cond_map"}


@pytest.mark.parametrize("entry, key, match", [
    ("rmse_dz", "scenes[1].figures[2].kind", "did you mean 'rmse_dx'"),
    ({"kind": "rmse_dx", "yy": "rmse"}, "scenes[1].figures[2].yy", "did you mean 'y'"),
    ({"kind": "rmse_dx", "y": "time_s"}, "scenes[1].figures[2].y", "allowed: rmse"),
    ({"kind": "time_n", "y": "rmse"}, "scenes[1].figures[2].y", "allowed: time_s"),
    ({"y": "rmse"}, "scenes[1].figures[2]", "needs kind"),
    ({"kind": "rmse_dx", "title": 3}, "scenes[1].figures[2].title", "string"),
    ({"kind": "rmse_dx", "name": "a/b"}, "scenes[1].figures[2].name", "names the file"),
    (42, "scenes[1].figures[2]", "expected a figure kind"),
    ({"kind": "rmse_dx", "panels": "etaa"}, "scenes[1].figures[2].panels", "did you mean 'eta'"),
    ({"kind": "rmse_dx", "panels": 3}, "scenes[1].figures[2].panels", "expected one of"),
    ({"kind": "rmse_dx", "panels": "class"}, "scenes[1].figures[2].panels", "unknown panels"),
    ({"kind": "time_n", "panels": "eta"}, "scenes[1].figures[2].panels", "applies only to"),
])
def test_validate_figure_errors_name_the_key(entry, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        validate_figure(entry, "scenes[1].figures[2]")
    assert err.value.key == key
    assert str(err.value).startswith(key + ":")


def test_two_figures_may_not_write_the_same_file():
    with pytest.raises(ConfigError, match="already used") as err:
        validate_figures(["rmse_dx", {"kind": "rmse_dx", "title": "again"}],
                               "scenes[0].figures")
    assert err.value.key == "scenes[0].figures[1]"
    ok = validate_figures(["rmse_dx", {"kind": "rmse_dx", "title": "x", "name": "b"}],
                                "scenes[0].figures")
    assert [s["name"] for s in ok] == ["rmse_dx", "b"]


def test_plot_results_never_overwrites_a_figure_with_another(run):
    # config.py validates entries one by one, so a repeated name can reach the manifest
    manifest = json.loads((run / "manifest.json").read_text())
    manifest["scenes"][1]["figures"] = ["rmse_dx", {"kind": "rmse_dx", "title": "again"}]
    (run / "manifest.json").write_text(json.dumps(manifest))
    paths = plot_results(run, formats=("png",), scenes=["extra"])
    assert [p.name for p in paths] == ["extra_rmse_dx.png", "extra_rmse_dx_2.png"]


def test_legends_name_layout_parameters_from_the_layout_params_column(tmp_path):
    # schema 2 tables hold the jitter inside layout_params; the legend still reads jitter=...
    rows = []
    for jitter in (0.1, 0.25):
        for r in _rows("j", "kgc", 1.0, (1 + jitter) * DX ** 2):
            del r["jitter"], r["ratio"]
            r.update(layout="jittered", layout_params=json.dumps({"base": "nodes",
                                                                  "jitter": jitter}))
            rows.append(r)
    pd.DataFrame(rows).to_parquet(tmp_path / "cases.parquet", index=False)
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"study": "x", "schema_version": 2, "scenes": [{"name": "j", "expect": []}]}))
    svg = plot_results(tmp_path, formats=("svg",))[0].read_text()
    assert "kgc, jitter=0.1:" in svg and "kgc, jitter=0.25:" in svg
    assert "layout_params" not in svg and "base=" not in svg  # base does not vary


# ------------------------------------------------------------------ panels

SIX = ("kgc", "cgck", "rk1", "rk2", "sph", "rk1_ig")


def _many_series_run(root):
    """'many': 6 methods x 6 eta = 36 series (as the 2D paper's test 1; over
    AUTO_PANEL_SERIES); 'sixteen': 4 x 4, as the 1D paper's figure 2."""
    rows = [r for i, m in enumerate(SIX) for eta in (1.0, 1.3, 1.5, 2.0, 2.5, 3.0)
            for r in _rows("many", m, eta, (1 + i + eta) * DX ** 2)]
    rows += [r for m in SIX[:4] for eta in (0.5, 1.0, 2.0, 3.0)
             for r in _rows("sixteen", m, eta, eta * DX ** 2)]
    pd.DataFrame(rows).to_parquet(root / "cases.parquet", index=False)
    many = ["rmse_dx", "rmse_classes", {"kind": "rmse_dx", "panels": "none"},
            {"kind": "rmse_time", "panels": "eta"}]
    (root / "manifest.json").write_text(json.dumps({"study": "x", "scenes": [
        {"name": "many", "figures": many, "expect": []},
        {"name": "sixteen", "figures": ["rmse_dx"], "expect": []}]}))
    return root


@pytest.fixture(scope="module")
def many(tmp_path_factory):
    root = _many_series_run(tmp_path_factory.mktemp("many"))
    return {p.stem: p.read_text() for p in plot_results(root, formats=("svg",))}


def _n_axes(svg: str) -> int:
    return svg.count('<g id="axes_')


def _axes_height_pt(svg: str) -> float:
    """The height of the first axes (its clip rectangle) of a figure with one axes."""
    return float(svg.split("<clipPath", 1)[1].split('height="', 1)[1].split('"', 1)[0])


def _height_pt(svg: str) -> float:
    return float(svg.split('height="', 1)[1].split("pt", 1)[0])


def test_a_scene_with_many_series_gets_a_panel_per_method(many):
    for stem in ("many_rmse_dx", "many_rmse_classes"):
        svg = many[stem]
        assert _n_axes(svg) == 6 and "one panel per method" in svg, stem
        assert "kgc, \u03b7=" not in svg  # the panel names the method; its legend the eta
    assert many["many_rmse_dx"].count("\u03b7=2: p=2.00 [2.00, 2.00]") == 6  # each panel
    by_eta = many["many_rmse_time_by_eta"]
    assert "Pareto front of the scene (all panels)" in by_eta
    assert _n_axes(by_eta) == 6 and "one panel per eta" in by_eta
    assert "kgc" in by_eta and "\u03b7=2.5" in by_eta  # the series, the panel titles


def test_the_1d_paper_default_stays_one_panel(many):
    # 16 series (figure 2 of the 1D paper): one axes, the legend beside it, as before
    svg = many["sixteen_rmse_dx"]
    assert _n_axes(svg) == 1 and "one panel per" not in svg
    assert "kgc, \u03b7=2: p=2.00" in many["sixteen_rmse_dx"]


def test_one_panel_of_many_series_grows_the_figure_to_hold_its_legend(many):
    one, _six = many["many_rmse_dx_by_none"], many["many_rmse_dx"]
    assert _n_axes(one) == 1
    # 36 entries (about 0.17 in each): the legend is taller than the default 4.8 in
    # (345.6 pt); the figure grows with it (bbox tight: the file's size is what was drawn)
    assert _height_pt(one) > 1.3 * 345.6
    # and the axes are not squashed: as tall as the default figure's (about 280 pt)
    assert _axes_height_pt(one) > 0.9 * _axes_height_pt(many["sixteen_rmse_dx"]) > 200
    assert _height_pt(many["sixteen_rmse_dx"]) < 345.6 + 10  # 16 entries fit: unchanged
    assert "kgc, \u03b7=1: p=2.00 [2.00, 2.00]" in one and "rk1_ig, \u03b7=3" in one


def test_default_panels_rules():
    from sphconv.plots.figures import AUTO_PANEL_SERIES, default_panels

    dx = validate_figure("rmse_dx", "k")
    assert default_panels(dx, AUTO_PANEL_SERIES, ["method", "eta"]) == "none"
    assert default_panels(dx, AUTO_PANEL_SERIES + 1, ["method", "eta"]) == "method"
    assert default_panels(dx, AUTO_PANEL_SERIES + 1, ["eta", "layout"]) == "layout"
    assert default_panels(dx, AUTO_PANEL_SERIES + 1, ["eta"]) == "none"  # 1 series a panel
    given = validate_figure({"kind": "rmse_dx", "panels": "layout"}, "k")
    assert given["name"] == "rmse_dx_by_layout" and validate_figure(given, "k") == given
    assert default_panels(given, 2, ["method"]) == "layout"
    classes = validate_figure("rmse_classes", "k")
    assert default_panels(classes, 2, ["method"]) == "method"
    assert default_panels(classes, 40, ["eta"]) == "class"


def test_log_axes_label_minor_ticks_only_in_a_narrow_view():
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    from sphconv.plots.parts import _tidy_log

    ax = Figure().add_subplot()
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(1.5e-2, 0.2)   # one power of ten in view (0.1): minor labels at 2 and 5
    ax.set_ylim(1e-16, 1.0)
    _tidy_log(ax)
    assert isinstance(ax.yaxis.get_minor_formatter(), NullFormatter)
    fmt = ax.xaxis.get_minor_formatter()
    assert [bool(fmt(v)) for v in (0.02, 0.03, 0.04, 0.05, 0.06, 0.2)] == [
        True, False, False, True, False, True]
    assert "10^{-2}" in fmt(0.02)
    ax.set_xlim(1e-3, 0.2)     # three powers of ten: no minor labels
    _tidy_log(ax)
    assert isinstance(ax.xaxis.get_minor_formatter(), NullFormatter)
