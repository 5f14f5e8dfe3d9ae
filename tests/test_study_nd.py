"""Studies in 2D and 3D (issue 14): the study file's dim and per-axis domain, the rows'
per-class errors against a slow recomputation from the per-particle files, the
round-off floor's constant against a lattice sum, the memory estimate, and the
schema-3 -> 4 upgrade."""
import json
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from reference_nd import error_classes

from sphconv.cli.main import main
from sphconv.config.load import parse_study
from sphconv.errors import ConfigError
from sphconv.run.norms import _gradient_integral, error_norms, particle_errors, rms
from sphconv.results.schema import COLUMNS, SCHEMA_VERSION, axis0, upgrade
from sphconv.config.sizes import bytes_per_particle, memory_estimate
from sphconv.run.study import expand

HEAD = '[study]\nname = "t"\n'


def _study(scene: str, defaults: str = ""):
    return parse_study(HEAD + (f"[defaults]\n{defaults}\n" if defaults else "")
                       + "[[scenes]]\n" + scene)


SCENE_2D = ('name = "s"\ndim = 2\nfunctions = [{ name = "mono" }]\nmethods = ["kgc"]\n'
            'eta = [1.3]\ndx = [0.5]\n')


# ----------------------------------------------------------------- the study file


def test_dim_and_a_per_axis_domain_reach_the_cases():
    st = _study(SCENE_2D.replace('dim = 2', 'dim = 2\ndomain = [[0, 2], [0, 1]]'))
    (scene,) = st.scenes
    assert scene.dim == 2 and scene.box == ((0.0, 2.0), (0.0, 1.0))
    (_, case), = expand(st)[0]
    assert case.dim == 2 and case.box == ((0.0, 2.0), (0.0, 1.0))
    assert json.loads(case.columns()["box"]) == [[0.0, 2.0], [0.0, 1.0]]
    assert axis0(case.box) == axis0(case.columns()["box"]) == (0.0, 2.0)
    assert case.lo_hi == ((0.0, 0.0), (2.0, 1.0))
    assert case.n_particles == 5 * 3  # nodes: (2/0.5 + 1) x (1/0.5 + 1)


def test_a_1d_scene_keeps_its_case_fields():
    st = _study('name = "s"\nfunctions = [{ name = "power", p = 2 }]\nmethods = ["kgc"]\n'
                'eta = [2.0]\ndx = [0.1]\n')
    (_, case), = expand(st)[0]
    assert case.dim == 1 and case.box == ((0.0, 2.0),) and case.lo_hi == (0.0, 2.0)
    assert case.columns()["box"] == "[[0.0, 2.0]]" and "a" not in case.columns()
    assert case.n_particles == 21


@pytest.mark.parametrize("change, key, words", [
    ('dim = 4', "scenes[0].dim", "must be <= 3"),
    ('domain = [[0, 2], [0, 1], [0, 1]]', "scenes[0].domain", "needs 2 intervals"),
    ('domain = [[0, 2], [1, 1]]', "scenes[0].domain[1]", "empty or reversed"),
    ('layout = "graded"', "scenes[0].layout", "1D only"),
    ('volumes = "voronoi"', "scenes[0].volumes", "1D only"),
    ('singular = "fallback"', "scenes[0].singular", "1D only"),
    ('dx = [0.3]', "scenes[0].dx[0]", "axis 0"),
])
def test_bad_nd_settings_name_the_key(change, key, words):
    name = change.split(" = ")[0]
    lines = [ln for ln in SCENE_2D.splitlines() if not ln.startswith(name + " =")]
    with pytest.raises(ConfigError) as e:
        _study("\n".join(lines + [change]) + "\n")
    assert key in str(e.value) and words in str(e.value), str(e.value)


def test_a_per_axis_domain_in_1d_and_hex_in_3d_are_refused():
    with pytest.raises(ConfigError, match="one interval per axis is for dim 2 and 3"):
        _study('name = "s"\ndomain = [[0, 2], [0, 1]]\nfunctions = ["power"]\n'
               'methods = ["kgc"]\neta = [2.0]\ndx = [0.1]\n')
    with pytest.raises(ConfigError, match="supports dim 2 only"):
        _study(SCENE_2D.replace("dim = 2", "dim = 3\nlayout = \"hex\"").replace(
            '"mono" }', '"bump" }'))


def test_a_1d_function_in_a_2d_scene_is_refused():
    with pytest.raises(ConfigError, match="scenes\\[0\\].functions"):
        _study(SCENE_2D.replace('{ name = "mono" }', '{ name = "power", p = 2 }'))


def test_defaults_check_an_nd_domain_and_volumes():
    with pytest.raises(ConfigError, match="defaults.domain"):
        _study(SCENE_2D, 'domain = [[0, 2], [2, 1]]')
    with pytest.raises(ConfigError, match="defaults.volumes"):
        _study(SCENE_2D, 'volumes = "voronio"')


# ----------------------------------------------------------------- the norms


def _old_1d_norms(grad, exact, interior):
    """The 1D norms exactly as sphconv.run.study computed them before 2D and 3D (git show
    ddfa345:sphconv/run/study.py, evaluate_case)."""
    from sphconv.run.norms import rms as _rms
    err = grad - exact
    finite = np.isfinite(grad)
    return dict(rmse=_rms(err), rmse_finite=_rms(err[finite]),
                rmse_interior=_rms(err[interior]), max_error=float(np.max(np.abs(err))),
                l1=float(np.mean(np.abs(err))))


def test_1d_norms_are_the_old_ones_bit_for_bit():
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 2.0, 41)
    exact = rng.normal(size=41)
    big = np.r_[1e308, np.ones(40)]  # a finite gradient whose error overflows
    for grad in (exact + rng.normal(size=41) * 1e-7, np.r_[np.nan, exact[1:]],
                 np.full(41, 1e200), big):
        ex = np.r_[-1e308, np.ones(40)] if grad is big else exact
        interior = (x - 0.0 >= 0.3) & (2.0 - x >= 0.3)
        classes = np.where(interior, 0, 1).astype(np.int8)
        with np.errstate(over="ignore", invalid="ignore"):
            new = error_norms(grad - ex, classes, x, np.isfinite(grad))
            old = _old_1d_norms(grad, ex, interior)
        for k, v in old.items():
            assert (math.isnan(v) and math.isnan(new[k])) or v == new[k], k
    assert math.isinf(new["rmse_finite"])  # the overflowing case: as before, not 0


def test_nd_norms_by_class_and_the_place_of_the_largest_error():
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 2, size=(60, 3))
    err = rng.normal(size=(60, 3))
    err[7] = np.nan
    classes = rng.integers(0, 3, size=60).astype(np.int8)
    out = error_norms(err, classes, x)
    e = np.linalg.norm(err, axis=1)  # the slow twin
    fin = np.isfinite(e)
    assert math.isnan(out["rmse"])
    assert out["rmse_finite"] == pytest.approx(np.sqrt(np.mean(e[fin] ** 2)), rel=1e-14)
    for c, name in enumerate(("rmse_interior", "rmse_face")):
        sel = fin & (classes == c)
        if (classes == c)[~fin].any():
            assert math.isnan(out[name])
        else:
            assert out[name] == pytest.approx(np.sqrt(np.mean(e[sel] ** 2)), rel=1e-14)
    i = int(np.nanargmax(e))
    assert (out["max_error_x"], out["max_error_y"], out["max_error_z"]) == tuple(x[i])
    assert out["max_error_class"] == ("interior", "face", "edge_corner")[classes[i]]
    assert out["n_interior"] + out["n_face"] + out["n_edge_corner"] == 60


def test_particle_errors_do_not_overflow_a_finite_row():
    err = np.array([[3e200, 4e200], [3.0, 4.0], [np.inf, 0.0]])
    e = particle_errors(err)
    assert e[0] == pytest.approx(5e200, rel=1e-15) and e[1] == 5.0 and np.isinf(e[2])
    assert rms(np.array([5e200, 5e200])) == pytest.approx(5e200, rel=1e-15)


@pytest.mark.parametrize("dim, exact", [(2, 3 * math.pi / 2), (3, 14 * math.pi / 5)])
def test_the_gradient_integral_is_the_closed_form(dim, exact):
    """S_(d-1) int_0^2 |w'(q)| q^(d-1) dq of the cubic spline: 2 pi (7/16 + 5/16) in 2D,
    4 pi (3/10 + 2/5) in 3D.  Simpson is exact to degree 3 and the knot q = 1 is a panel
    end, so only the q^4 pieces leave an error, ~1e-14 at 4096 intervals: 1e-12."""
    assert _gradient_integral("cubic_spline", dim) == pytest.approx(exact, rel=1e-12)


@pytest.mark.parametrize("dim, kappa", [(2, None), (2, 3.0), (3, 1.5)])
def test_the_roundoff_floor_is_eps_max_f_times_the_lattice_sum_of_grad_w(dim, kappa):
    """roundoff_floor with no condition number is eps max|f| sum_j V_j |grad W_ij| (h
    of 4 dx, kappa overrides included: the s^(1-d) factor); the lattice sum at the
    centre approximates the integral to O((dx/h)^2): 2e-2 (measured below 5e-4)."""
    import sphconv
    from sphconv.run.norms import roundoff_floor

    dx, h = 0.25, 1.0
    x, vol = sphconv.make_particles("nodes", -4.0, 4.0, dx, dim=dim)
    prep = sphconv.prepare(x, vol, h, kappa=kappa)
    f = np.full(x.shape[0], 3.0)
    floor = roundoff_floor(prep, f, h, np.array([]))
    k = prep.kernel
    total = sum(math.hypot(*k.gradient_nd(p, h, kappa)) for p in x) * dx ** dim
    eps = np.finfo(np.float64).eps
    assert floor == pytest.approx(eps * 3.0 * total / h, rel=2e-2)


def test_memory_estimate():
    assert bytes_per_particle(1) == 112 and bytes_per_particle(3) == 185
    assert memory_estimate(1000, 1) == 112_000
    base = memory_estimate(1000, 3, basis=10, threads=1, support=0.0)
    assert base == 185_000
    more = memory_estimate(1000, 3, basis=10, threads=2, support=2.6)
    assert more - base == 2 * math.ceil(7.8 ** 3) * 8 * (2 * 3 + 2 + 10)


# ----------------------------------------------------------------- a whole 2D run


STUDY_2D = '''[study]
name = "nd"
[defaults]
dim = 2
timing = { budget_s = 0.0 }
[[scenes]]
name = "box"
domain = [[0, 2], [0, 1]]
functions = [{ name = "mono", terms = [[1.0, 2, 0], [1.0, 0, 2], [1.0, 1, 1]], label = "q" }]
methods = ["kgc", "rk2"]
eta = [1.3]
dx = [0.25, 0.125]
figures = ["rmse_dx"]
'''


@pytest.fixture(scope="module")
def run_2d(tmp_path_factory):
    root = tmp_path_factory.mktemp("nd")
    cfg = root / "nd.toml"
    cfg.write_text(STUDY_2D)
    res = CliRunner().invoke(main, ["run", str(cfg), "--out", str(root / "out"), "-q",
                                    "--particles", "all"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return root / "out"


def test_the_rows_agree_with_a_recomputation_from_the_particles(run_2d):
    df = pd.read_parquet(run_2d / "cases.parquet")
    assert list(df.columns) == [c.name for c in COLUMNS] and len(df) == 4
    for _, row in df.iterrows():
        p = pd.read_parquet(run_2d / "particles" / f"{row.case_id}.parquet")
        x = p[["x", "y"]].to_numpy()
        err = p[["gradient_x", "gradient_y"]].to_numpy() - p[["exact_x", "exact_y"]].to_numpy()
        e = np.linalg.norm(err, axis=1)
        assert np.allclose(p["error"], e, rtol=1e-14, atol=0)
        # the slow twin of the classes: tests/reference_nd.error_classes
        cls = error_classes(x, (0.0, 0.0), (2.0, 1.0), row.kappa * row.h)
        assert (p["class"].to_numpy() == cls).all()
        assert row.n_interior == (cls == "interior").sum() and row.n_face == (cls == "face").sum()
        assert row.n_edge_corner == (cls == "edge_corner").sum()
        assert row.rmse == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-13)
        for name, c in (("rmse_interior", "interior"), ("rmse_face", "face"),
                        ("rmse_edge_corner", "edge_corner")):
            sel = cls == c
            want = np.sqrt(np.mean(e[sel] ** 2)) if sel.any() else math.nan
            assert row[name] == pytest.approx(want, rel=1e-13, nan_ok=True), name
        i = int(np.argmax(e))
        assert (row.max_error_x, row.max_error_y) == tuple(x[i]) and math.isnan(row.max_error_z)
        assert row.max_error_class == cls[i] and row.max_error == e[i]
        assert row.mem_bytes == memory_estimate(row.n_particles, 2, 2 if row.method == "kgc"
                                                else 6, 1, row.kappa * row.eta)
    rk2 = df[df.method == "rk2"]
    assert (rk2.status == "roundoff").all()  # a quadratic: reproduced at every particle
    kgc = df[df.method == "kgc"]
    # at dx = 0.25 every support crosses a face of [0, 1] in y (radius 0.65): no interior
    assert kgc.rmse_interior.isna().tolist() == [True, False]
    assert (kgc.rmse_interior.dropna() < 1e-13).all() and (kgc.rmse_face > 1e-3).all()


def test_a_2d_run_plots_and_checks(run_2d):
    res = CliRunner().invoke(main, ["plot", str(run_2d), "--format", "png"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert (run_2d / "figures" / "box_rmse_dx.png").stat().st_size > 0


# ----------------------------------------------------------------- schema 3 -> 5


def test_a_schema_3_table_upgrades_with_its_values_kept(run_2d):
    """A schema-3 table (1D only: the domain in columns ``a`` and ``b`` after ``seed``)
    comes out in the current schema: the 2D/3D columns added as not recorded, ``box``
    made of ``a`` and ``b``, every other value kept."""
    df = pd.read_parquet(run_2d / "cases.parquet")
    new = ["dim", "box", "rmse_face", "rmse_edge_corner", "n_face", "n_edge_corner",
           "max_error_class", "max_error_x", "max_error_y", "max_error_z", "mem_bytes"]
    old = df.drop(columns=new)
    old.insert(old.columns.get_loc("seed") + 1, "a", 0.0)
    old.insert(old.columns.get_loc("a") + 1, "b", 2.0)
    up = upgrade(old, 3)
    assert list(up.columns) == list(df.columns) and SCHEMA_VERSION == 5
    assert (up["dim"] == 1).all() and (up["n_face"] == -1).all() and up["rmse_face"].isna().all()
    assert (up["box"] == "[[0.0, 2.0]]").all()
    kept = [c for c in df.columns if c not in new]
    pd.testing.assert_frame_equal(up[kept], df[kept])


@pytest.mark.parametrize("entry, key", [
    ('{ kind = "error_map", dx = 0.3 }', "figures[0].dx"),
    ('{ kind = "cond_map", eta = 7.0 }', "figures[0].eta"),
    ('{ kind = "error_map", function = "zz" }', "figures[0].function"),
])
def test_a_map_of_what_the_scene_does_not_compute_is_refused_on_load(entry, key):
    with pytest.raises(ConfigError) as e:
        _study(SCENE_2D + f"figures = [{entry}]\n")
    assert f"scenes[0].{key}" in str(e.value) and "is not a" in str(e.value)


def test_a_reduced_run_of_a_map_at_a_dropped_dx_draws_the_default(tmp_path):
    cfg = tmp_path / "m.toml"
    cfg.write_text(HEAD + "[[scenes]]\n" + SCENE_2D.replace("dx = [0.5]", "dx = [0.5, 0.25]")
                   + 'figures = [{ kind = "error_map", dx = 0.25 }]\ntiming = { budget_s = 0.0 }\n')
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["run", str(cfg), "--out", str(out), "-q", "--max-levels", "1"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert len(list((out / "particles").glob("*.parquet"))) == 1  # the map's case, dx = 0.5
    res = CliRunner().invoke(main, ["plot", str(out), "--format", "png"], catch_exceptions=False)
    assert res.exit_code == 0, res.output


def test_lattice_classes_are_symmetric_when_the_support_is_a_whole_number_of_dx():
    """kappa eta = 6 on nodes of [0, 2]^2 at dx = 0.1: the particles 6 dx from a face only
    touch it, at the low face and at the high one alike: 9 x 9 interior particles."""
    import sphconv
    from sphconv.particles import get_layout

    x, _ = sphconv.make_particles("nodes", 0.0, 2.0, 0.1, dim=2)
    cls = get_layout("nodes", 2).classify(x, (0.0, 0.0), (2.0, 2.0), 2.0 * 3.0 * 0.1)
    assert int((cls == 0).sum()) == 81
    ref = error_classes(x, (0.0, 0.0), (2.0, 2.0), 2.0 * 3.0 * 0.1)
    assert (np.asarray(["interior", "face", "edge_corner"])[cls] == ref).all()
