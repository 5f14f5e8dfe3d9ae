"""The nD figures: rmse per error class, error and condition maps, and the
work-precision pieces (cheapest table, series labels) on tables with dim and box.

A finished run is built by hand in tmp_path (cases.parquet, manifest.json and the
per-particle files the maps need, shaped as the schema-4 files are); nothing runs the
engine.  Drawing is checked by the files written and the text of their SVGs.
"""
import json
import math

import numpy as np
import pandas as pd
import pytest

from sphconv.analysis.cheapest import cheapest_table
from sphconv.errors import ConfigError, UserError
from sphconv.plots.figures import MAP_MAX_PARTICLES, map_cases, map_rows, validate_figure
from sphconv.plots.maps import plane_mask
from sphconv.plots.draw import plot_results
from sphconv.results.schema import SCHEMA_VERSION

DX2 = (0.4, 0.2, 0.1, 0.05)


def _case(scene, cid, method, eta, dx, n, dim, box, function="poly(q)", seed=0, **err):
    """One row of a cases table (the columns the readers use)."""
    rmse = err.get("rmse", 0.5 * dx ** 1.5)
    return {
        "scene": scene, "case_id": cid, "function": function, "function_name": "poly",
        "function_params": "{}", "method": method, "kernel": "cubic_spline", "kappa": 2.0,
        "eta": eta, "layout": "nodes", "layout_params": "{}", "seed": seed, "dim": dim,
        "box": json.dumps(box),
        "dx": dx, "volumes": "uniform", "cond_limit": 1e12, "singular": "nan",
        "n_particles": n, "h": eta * dx, "rmse": rmse, "rmse_finite": rmse,
        "rmse_interior": err.get("rmse_interior", 0.1 * dx ** 2),
        "rmse_face": err.get("rmse_face", 0.6 * dx ** 1.5),
        "rmse_edge_corner": err.get("rmse_edge_corner", math.nan),
        "max_error": 3 * rmse, "l1": rmse / 2, "roundoff_floor": 1e-16 / dx,
        "status": "ok", "message": "", "time_s": 1e-6 * n * eta, "time_min_s": 0.9e-6 * n * eta,
        "time_max_s": 1.1e-6 * n * eta, "time_unstable": 0, "threads": 1,
    }


BOX2 = [[0.0, 2.0], [0.0, 1.0]]
BOX3 = [[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]


def _cases_2d():
    rows = []
    for method, etas in (("kgc", (1.0, 1.3, 2.0)), ("rk1", (1.0, 1.2))):
        for eta in etas:
            for dx in DX2:
                n = int(round(2 / dx + 1) * round(1 / dx + 1))
                rows.append(_case("sq", f"sq-{method}-{eta}-{dx}", method, eta, dx, n, 2, BOX2))
    # a level too large for the default map (N above MAP_MAX_PARTICLES)
    rows.append(_case("sq", "sq-kgc-1.3-big", "kgc", 1.3, 0.01, MAP_MAX_PARTICLES + 1, 2, BOX2))
    return rows


def _lattice(box, dx):
    axes = [np.linspace(a, b, int(round((b - a) / dx)) + 1) for a, b in box]
    grid = np.meshgrid(*axes, indexing="ij")
    return [g.ravel() for g in grid]


def _particles(coords, corner_nan=True):
    """A schema-4 particle file: error grows towards the boundary; the 4 corner particles
    of the first two axes are flagged (NaN), one more is flagged with a fallback value."""
    dim = len(coords)
    names = ("x", "y", "z")[:dim]
    x = np.column_stack(coords)
    lo, hi = x.min(axis=0), x.max(axis=0)
    dist = np.minimum(x - lo, hi - x).min(axis=1)
    err = 1e-6 * np.exp(-10 * dist) + 1e-9
    flag = np.zeros(len(x), dtype=np.int8)
    corner = np.all(np.isclose(x[:, :2], lo[:2]) | np.isclose(x[:, :2], hi[:2]), axis=1)
    if corner_nan:
        err[corner] = np.nan
        flag[corner] = 2
    flag[np.flatnonzero(~corner)[0]] = 2  # fallback: flagged, finite value
    df = {n: x[:, i] for i, n in enumerate(names)}
    df.update(volume=1.0, f=0.0, error=err, cond=1.0 + 1e3 * np.exp(-10 * dist),
              flag=flag, n_neighbours=13,
              **{f"gradient_{n}": 0.0 for n in names}, **{f"exact_{n}": 0.0 for n in names},
              **{"class": "interior"})
    return pd.DataFrame(df)


def _write_run(root):
    cases = _cases_2d()
    for method in ("kgc", "rk2"):
        for dx in (0.5, 0.25):
            cases.append(_case("cube", f"cube-{method}-{dx}", method, 1.5, dx,
                               int(round(1 / dx + 1)) ** 3, 3, BOX3,
                               rmse_edge_corner=2 * dx ** 1.5))
    cases.append(_case("line", "line-kgc", "kgc", 1.3, 0.1, 21, 1, [[0.0, 2.0]]))
    table = pd.DataFrame(cases)
    table.to_parquet(root / "cases.parquet", index=False)
    maps2 = [validate_figure(f, "f") for f in
             ("error_map", {"kind": "cond_map", "dx": 0.1, "eta": 1.0})]
    scenes = [
        {"name": "sq", "title": "Square 2D",
         "figures": ["rmse_classes", "rmse_time", *maps2], "expect": []},
        {"name": "cube", "title": "Cube 3D", "figures": ["error_map"], "expect": []},
        {"name": "line", "title": "Line 1D", "figures": ["error_map"], "expect": []},
    ]
    (root / "manifest.json").write_text(json.dumps(
        {"study": "nd", "schema_version": SCHEMA_VERSION, "scenes": scenes}))
    (root / "particles").mkdir()
    for s in scenes:
        rows = table[table["scene"] == s["name"]]
        figs = [validate_figure(f, "f") for f in s["figures"]]
        for _, r in rows[map_cases(figs, rows)].iterrows():
            box = json.loads(r["box"])
            parts = _particles(_lattice(box, r["dx"]))
            if r["dim"] == 1:
                parts = parts.rename(columns={"gradient_x": "gradient", "exact_x": "exact"})
            parts.to_parquet(root / "particles" / f"{r['case_id']}.parquet", index=False)
    return root, table


@pytest.fixture(scope="module")
def plotted(tmp_path_factory):
    root, table = _write_run(tmp_path_factory.mktemp("nd"))
    paths = plot_results(root, formats=("svg",))
    return root, table, {p.stem: p.read_text() for p in paths}


# ------------------------------------------------------------------ drawing


def test_every_map_and_class_figure_is_written(plotted):
    root, _, svgs = plotted
    assert set(svgs) == {"sq_rmse_classes", "sq_rmse_time", "sq_error_map",
                         "sq_cond_map_dx0.1_eta1", "cube_error_map", "line_error_map"}
    for stem in svgs:
        assert (root / "figures" / f"{stem}.svg").stat().st_size > 5000  # drawn, not empty


def test_maps_count_nan_and_fallback_particles_in_the_legend(plotted):
    _, _, svgs = plotted
    # each 2D panel: the 4 corners NaN, one flagged particle with a finite value
    assert svgs["sq_error_map"].count("flagged / NaN: 4") == 2  # kgc and rk1
    assert svgs["sq_error_map"].count("flagged, fallback value: 1") == 2
    assert "log10 error" in svgs["sq_error_map"]
    assert "log10 cond" in svgs["sq_cond_map_dx0.1_eta1"]


def test_default_map_panels_name_their_eta(plotted):
    _, _, svgs = plotted
    # kgc: smallest eta >= 1.3 is 1.3; rk1 has only 1.0 and 1.2: its largest
    assert "kgc, η=1.3" in svgs["sq_error_map"] and "rk1, η=1.2" in svgs["sq_error_map"]
    assert "dx=0.05" in svgs["sq_error_map"]


def test_3d_map_draws_a_slice_and_a_face_per_method(plotted):
    _, _, svgs = plotted
    svg = svgs["cube_error_map"]
    assert svg.count("slice z=0.5") == 2 and svg.count("face z=0") == 2
    # the face z = 0 holds 2 corners (x, y at the ends) of its 4: NaN; the slice too
    assert svg.count("flagged / NaN: 4") == 4


def test_class_figure_shows_each_class_slope(plotted):
    _, _, svgs = plotted
    svg = svgs["sq_rmse_classes"]
    # rmse = 0.5 dx^1.5, interior 0.1 dx^2, face 0.6 dx^1.5; edge_corner all NaN: left out
    # two methods: one panel per method, the classes as line styles, slopes per series
    assert "one panel per method" in svg
    assert svg.count("all 1.50, interior 2.00, face 1.50") == 5  # kgc 3 eta, rk1 2 eta
    assert "all particles (thick)" in svg and "interior particles" in svg
    assert "edge/corner" not in svg


def test_class_figure_with_one_panel_per_class(tmp_path):
    root, _ = _write_run(tmp_path)
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["scenes"][0]["figures"] = [{"kind": "rmse_classes", "panels": "class"}]
    (root / "manifest.json").write_text(json.dumps(manifest))
    path, = plot_results(root, formats=("svg",), scenes=["sq"])
    assert path.name == "sq_rmse_classes_by_class.svg"
    svg = path.read_text()
    assert "all p=1.50" in svg and "interior p=2.00" in svg and "face p=1.50" in svg
    assert "interior (rmse_interior)" in svg and "edge/corner" not in svg  # panel titles


def test_a_missing_particle_file_gives_a_panel_that_says_so(tmp_path):
    root, table = _write_run(tmp_path)
    kgc = table[(table["scene"] == "sq") & (table["method"] == "kgc") & (table["eta"] == 1.3)
                & (table["dx"] == 0.05)]
    (root / "particles" / f"{kgc['case_id'].iloc[0]}.parquet").unlink()
    svg = plot_results(root, formats=("svg",), scenes=["line"])[0].read_text()
    assert "flagged / NaN: 2" in svg  # 1D: the two ends
    path = [p for p in plot_results(root, formats=("svg",), scenes=["sq"])
            if p.stem == "sq_error_map"][0]
    assert "no per-particle file" in path.read_text()


# ------------------------------------------------------------------ map_cases


def test_map_cases_defaults_are_deterministic():
    poly = pd.DataFrame(_cases_2d())
    spec = validate_figure("error_map", "f")
    picked = poly[map_cases([spec], poly)]
    # dx = 0.01 has more than MAP_MAX_PARTICLES particles: the finest below is 0.05
    assert sorted(zip(picked["method"], picked["eta"], picked["dx"])) == [
        ("kgc", 1.3, 0.05), ("rk1", 1.2, 0.05)]
    # the function: the first label in sorted order
    other = [{**r, "function": "a_first", "case_id": r["case_id"] + "a"} for r in _cases_2d()]
    both = pd.concat([poly, pd.DataFrame(other)], ignore_index=True)
    assert set(both[map_cases([spec], both)]["function"]) == {"a_first"}
    shuffled = poly.sample(frac=1.0, random_state=3)
    assert set(shuffled[map_cases([spec], shuffled)]["case_id"]) == set(picked["case_id"])
    assert not map_cases([validate_figure("rmse_dx", "f")], poly).any()


def test_map_rows_with_given_keys():
    table = pd.DataFrame(_cases_2d())
    spec = validate_figure({"kind": "cond_map", "dx": 0.2, "eta": 1.3, "function": "poly"},
                           "f")
    rows = map_rows(spec, table)
    assert list(rows["method"]) == ["kgc"] and list(rows["dx"]) == [0.2]  # rk1 has no 1.3
    with pytest.raises(UserError, match="its dx: 0.4, 0.2, 0.1, 0.05"):
        map_rows(validate_figure({"kind": "error_map", "dx": 0.3, "function": "poly(q)"},
                                 "f"), table, "scene 'sq'")
    with pytest.raises(UserError, match="its eta: 1, 1.2, 1.3, 2"):
        map_rows(validate_figure({"kind": "error_map", "eta": 5, "function": "poly(q)"},
                                 "f"), table)
    with pytest.raises(UserError, match="did you mean 'poly.q.'"):
        map_rows(validate_figure({"kind": "error_map", "function": "poly(z)"}, "f"), table)


def test_the_smallest_seed_is_drawn():
    rows = [_case("s", f"s{seed}", "kgc", 1.3, 0.1, 100, 2, BOX2, seed=seed)
            for seed in (3, 1, 2)]
    picked = map_rows(validate_figure("error_map", "f"), pd.DataFrame(rows))
    assert list(picked["case_id"]) == ["s1"]


# ------------------------------------------------------------------ validation


def test_map_entries_normalise_and_are_idempotent():
    spec = validate_figure("error_map", "k")
    assert spec == {"kind": "error_map", "y": "error", "title": None, "name": "error_map",
                    "dx": None, "eta": None, "function": None}
    given = validate_figure({"kind": "cond_map", "dx": 0.05, "eta": 1.5}, "k")
    assert given["name"] == "cond_map_dx0.05_eta1.5" and given["y"] == "cond"
    assert validate_figure(given, "k") == given
    assert "dx" not in validate_figure("rmse_classes", "k")  # only the maps carry them


@pytest.mark.parametrize("entry, key, match", [
    ({"kind": "rmse_dx", "dx": 0.1}, "f[0].dx", "applies only to the maps"),
    ({"kind": "error_map", "dx": -1}, "f[0].dx", "must be positive"),
    ({"kind": "error_map", "eta": "big"}, "f[0].eta", "expected a number"),
    ({"kind": "error_map", "function": 3}, "f[0].function", "a string"),
    ({"kind": "error_map", "dz": 0.1}, "f[0].dz", "did you mean 'dx'"),
    ({"kind": "error_map", "y": "rmse"}, "f[0].y", "allowed: error"),
    ({"kind": "rmse_classes", "y": "rmse_interior"}, "f[0].y", "allowed: rmse"),
])
def test_bad_map_entries_name_the_key(entry, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        validate_figure(entry, "f[0]")
    assert err.value.key == key


# ------------------------------------------------------------------ 3D slices


def test_plane_mask_picks_the_lattice_plane_nearest_the_centre():
    x, y, z = _lattice(BOX3, 0.25)  # 5 levels: 0, 0.25, ..., 1
    m = plane_mask(z, 0.5, 0.25)
    assert m.sum() == 25 and np.all(z[m] == 0.5)
    face = plane_mask(z, 0.0, 0.25)
    assert face.sum() == 25 and np.all(z[face] == 0.0)
    # 4 cell-centred levels 0.125 ... 0.875: the centre 0.5 ties 0.375 and 0.625: the lower
    zc = np.repeat([0.125, 0.375, 0.625, 0.875], 16)
    assert set(zc[plane_mask(zc, 0.5, 0.25)]) == {0.375}


def test_plane_mask_takes_a_band_of_an_unstructured_set():
    z = np.random.default_rng(0).uniform(0.0, 1.0, 2000)
    m = plane_mask(z, 0.5, 0.1)
    assert np.all(np.abs(z[m] - 0.5) <= 0.05) and m.sum() == np.sum(np.abs(z - 0.5) <= 0.05)
    assert 100 < m.sum() < 300  # about 10% of 2000 uniform points


# ------------------------------------------------------------------ work precision in nD


def test_cheapest_table_shows_the_dimension_of_each_row():
    rows = [_case("s2", f"a{dx}", "kgc", 1.3, dx, int(1 / dx ** 2), 2, BOX2) for dx in DX2]
    rows += [_case("s3", f"b{dx}", "rk2", 1.3, dx, int(1 / dx ** 3), 3, BOX3) for dx in DX2]
    md = cheapest_table(pd.DataFrame(rows), targets=[1e-1])
    lines = md.splitlines()
    assert lines[0].startswith("| scene | dim | function |")
    assert lines[2].startswith("| s2 | 2 | poly(q) | 1e-01 | kgc |")
    assert lines[3].startswith("| s3 | 3 | poly(q) | 1e-01 | rk2 |")
    assert all(len(ln.split("|")) == len(lines[0].split("|")) for ln in lines[:4])
    # a 1D table reads as before: no dim column
    one = [_case("s1", f"c{dx}", "kgc", 1.3, dx, int(2 / dx), 1, [[0.0, 2.0]]) for dx in DX2]
    assert cheapest_table(pd.DataFrame(one), targets=[1e-1]).startswith("| scene | function |")


def test_cheapest_variant_names_the_box_not_its_axis_0_ends():
    rows = [_case("s", f"{i}-{dx}", "kgc", 1.3, dx, 100, 2, box, rmse=(1 + i) * dx ** 2)
            for i, box in enumerate((BOX2, [[0.0, 1.0], [0.0, 1.0]])) for dx in DX2]
    md = cheapest_table(pd.DataFrame(rows), targets=[1e-2])
    assert "box=[[0, 2], [0, 1]]" in md and "a=" not in md and "b=" not in md


def test_series_of_different_boxes_are_told_apart_in_the_legend(tmp_path):
    rows = [_case("s", f"{i}-{dx}", "kgc", 1.3, dx, 100, 2, box)
            for i, box in enumerate((BOX2, [[0.0, 1.0], [0.0, 1.0]])) for dx in DX2]
    pd.DataFrame(rows).to_parquet(tmp_path / "cases.parquet", index=False)
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"study": "x", "schema_version": SCHEMA_VERSION,
         "scenes": [{"name": "s", "figures": ["rmse_time"], "expect": []}]}))
    svg = plot_results(tmp_path, formats=("svg",))[0].read_text()
    assert "kgc, box=[[0, 2], [0, 1]]" in svg and "kgc, box=[[0, 1], [0, 1]]" in svg
