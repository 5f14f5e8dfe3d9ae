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

from sphconv import plots
from sphconv.errors import ConfigError, UserError
from sphconv.figures import FAIL_COLOUR
from sphconv.plots import FIGURES, METHOD_STYLES, method_style, plot_results, validate_figure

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
    assert spec == {"kind": "rmse_dx", "y": "rmse", "title": None, "name": "rmse_dx"}
    assert validate_figure(spec, "k") == spec
    inner = validate_figure({"kind": "rmse_dx", "y": "rmse_interior"}, "k")
    assert inner["name"] == "rmse_dx_rmse_interior"
    assert validate_figure({"kind": "time_n"}, "k")["y"] == "time_s"
    assert set(FIGURES) == {"rmse_dx", "rmse_time", "time_n"}


@pytest.mark.parametrize("entry, key, match", [
    ("rmse_dz", "scenes[1].figures[2].kind", "did you mean 'rmse_dx'"),
    ({"kind": "rmse_dx", "yy": "rmse"}, "scenes[1].figures[2].yy", "did you mean 'y'"),
    ({"kind": "rmse_dx", "y": "time_s"}, "scenes[1].figures[2].y", "allowed: rmse"),
    ({"kind": "time_n", "y": "rmse"}, "scenes[1].figures[2].y", "allowed: time_s"),
    ({"y": "rmse"}, "scenes[1].figures[2]", "needs kind"),
    ({"kind": "rmse_dx", "title": 3}, "scenes[1].figures[2].title", "string"),
    ({"kind": "rmse_dx", "name": "a/b"}, "scenes[1].figures[2].name", "names the file"),
    (42, "scenes[1].figures[2]", "expected a figure kind"),
])
def test_validate_figure_errors_name_the_key(entry, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        validate_figure(entry, "scenes[1].figures[2]")
    assert err.value.key == key
    assert str(err.value).startswith(key + ":")


def test_two_figures_may_not_write_the_same_file():
    with pytest.raises(ConfigError, match="already used") as err:
        plots.validate_figures(["rmse_dx", {"kind": "rmse_dx", "title": "again"}],
                               "scenes[0].figures")
    assert err.value.key == "scenes[0].figures[1]"
    ok = plots.validate_figures(["rmse_dx", {"kind": "rmse_dx", "title": "x", "name": "b"}],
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
