"""User methods (sphconv.plugin): the contract, the neighbour map, names in study files,
the cache key, the verification harness, and the installed example plugin (examples/cspm,
installed by `make install`).

The slow twin of the pair map is a brute-force double loop over every particle pair; the
slow twin of a user method is the built-in method with the same formula.
"""
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import sphconv
import sphconv.api
import sphconv.plugin
import sphconv.results.store
from sphconv.cli.main import main
from sphconv.config.load import parse_study
from sphconv.errors import ConfigError
from sphconv.plugin.pairs import build_pairs
from sphconv.plugin.discover import entry_point_names, is_spec, source_fingerprint
from sphconv.testing import check_method
from study_runs import as_in_a_new_process

SPH_DIFF = '''
import numpy as np
import sphconv.plugin as sp

SCALE = 1.0

@sp.method(degree=0, needs="one", description="difference-form SPH in NumPy")
def numpy_sph_diff(ctx):
    p = ctx.pairs
    df = ctx.f[p.j] - np.repeat(ctx.f, p.counts, axis=0)
    for k in range(ctx.dim):
        ctx.grad[:, :, k] = SCALE * np.add.reduceat(df * p.gw[:, k:k + 1], p.start[:-1]) / ctx.h

@sp.method(degree=1, needs="linear", description="claims degree 1, but is sph_diff")
def liar(ctx):
    numpy_sph_diff(ctx)

@sp.method(degree=0, needs="one")
def bad_flag(ctx):
    ctx.flag[:] = 7

@sp.method(degree=0, needs="one")
def leaky(ctx):
    numpy_sph_diff(ctx)
    ctx.flag[0] = sp.FLAG_SINGULAR          # flagged, but leaves its finite value

@sp.method(degree=3, needs="one")
def inflated(ctx):                          # sph_diff, reporting a huge cond
    numpy_sph_diff(ctx)
    ctx.cond[:] = 0.9 * ctx.cond_limit

@sp.method(degree=0, needs="basis", order=2)
def few_liar(ctx):                          # needs C(2 + d, d), flags only when alone
    numpy_sph_diff(ctx)
    ctx.flag[ctx.pairs.counts < 2] = sp.FLAG_FEW

@sp.method(degree=-1, needs="one")
def silent_nan(ctx):                        # writes nothing: every gradient stays NaN
    pass

def not_a_method(ctx):
    pass
'''


@pytest.fixture()
def usermod(tmp_path, monkeypatch):
    """A fresh module name per test (imports are cached per process)."""
    name = f"um_{abs(hash(str(tmp_path))) % 10**8}"
    (tmp_path / f"{name}.py").write_text(SPH_DIFF)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _particles(d, dx=0.1):
    x, vol = sphconv.make_particles("jittered", 0.0, 1.0, dx, dim=d, seed=3)
    return x, vol


@pytest.mark.parametrize("d", [1, 2, 3])
def test_pairs_equal_a_brute_force_neighbour_search(d):
    x, vol = _particles(d, 0.1 if d < 3 else 0.2)
    h = 1.3 * (0.1 if d < 3 else 0.2)
    prep = sphconv.prepare(x if d > 1 else x.reshape(-1, 1), vol, h)
    p = build_pairs(prep)
    xs, r = prep.x, prep.radius
    for i in range(prep.n):
        want = [j for j in range(prep.n) if math.sqrt(sum((xs[i, k] - xs[j, k]) ** 2
                                                          for k in range(d))) < r]
        got = p.j[p.start[i]:p.start[i + 1]]
        assert sorted(got.tolist()) == want
        assert len(set(got.tolist())) == len(got)
    s = (xs[np.repeat(np.arange(prep.n), p.counts)] - xs[p.j]) / h
    # the gather multiplies by 1/h, this divides by h: one rounding apart (|s| <= 2)
    assert np.allclose(p.s, s, rtol=1e-15, atol=1e-15)
    # the SPH gradient and interpolant from the pairs equal the built-in sph and the
    # kernel sums, to round-off (sums in another order)
    f = np.sin(3.0 * xs[:, 0])
    i_of = np.repeat(np.arange(prep.n), p.counts)
    mine = np.zeros((prep.n, d))
    np.add.at(mine, i_of, -(p.gw * f[p.j][:, None]) / h)  # sum V_j f_j grad_i W_ij
    ref = sphconv.gradient("sph", xs, prep.volume, f, h).grad.reshape(prep.n, d)
    assert np.allclose(mine, -ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    shepard = np.zeros(prep.n)
    np.add.at(shepard, i_of, p.w / prep.volume[p.j])
    assert np.allclose(shepard, sphconv.api.kernel_sums(xs, h), rtol=1e-12)


@pytest.mark.parametrize("d", [1, 2])
def test_a_numpy_method_equals_the_builtin_it_copies(usermod, d):
    x, vol = _particles(d)
    f = np.cos(2.0 * (x if d == 1 else x[:, 0] + x[:, 1]))
    a = sphconv.gradient(f"{usermod}:numpy_sph_diff", x, vol, f, 0.13)
    b = sphconv.gradient("sph_diff", x, vol, f, 0.13)
    assert a.grad.shape == b.grad.shape == ((len(x),) if d == 1 else (len(x), d))
    # the same sums in another order: round-off of the largest term (|grad| ~ 2)
    assert np.allclose(a.grad, b.grad, rtol=0, atol=1e-13)
    assert not np.array_equal(a.flag, np.ones_like(a.flag))
    two = sphconv.gradient(f"{usermod}:numpy_sph_diff", x, vol, np.stack([f, 2 * f], 1), 0.13)
    assert two.grad.shape == ((len(x), 2) if d == 1 else (len(x), 2, d))


def test_sphconv_masks_and_refuses_what_breaks_the_contract(usermod):
    x, vol = _particles(2)
    f = x[:, 0].copy()
    res = sphconv.gradient(f"{usermod}:leaky", x, vol, f, 0.13)
    assert (res.flag != 0).sum() == 1 and np.isnan(res.grad[res.flag != 0]).all()
    assert np.isfinite(res.grad[res.flag == 0]).all()
    with pytest.raises(RuntimeError, match="wrote flag 7"):
        sphconv.gradient(f"{usermod}:bad_flag", x, vol, f, 0.13)


def test_bad_names_are_refused_with_the_key(usermod, tmp_path):
    def study(method):
        return textwrap.dedent(f'''
            [study]
            name = "u"
            [[scenes]]
            name = "s"
            domain = [0.0, 1.0]
            functions = [{{ name = "power", p = 2 }}]
            methods = ["{method}"]
            eta = [1.5]
            dx = [0.1]
            ''')
    cases = [("nosuchmodule_xyz:fn", "no module named 'nosuchmodule_xyz'"),
             (f"{usermod}:missing", "has no attribute 'missing'"),
             (f"{usermod}:not_a_method", "decorate the function with @sphconv.plugin.method"),
             ("cspn", "did you mean")]
    for method, message in cases:
        with pytest.raises(ConfigError, match="scenes\\[0\\].methods\\[0\\]") as e:
            parse_study(study(method))
        assert message in str(e.value)


def _plugin_study(tmp_path, name):
    """A study of sph_diff and ``name``:numpy_sph_diff (the module written beside it) on
    two dx levels; returns its path."""
    (tmp_path / f"{name}.py").write_text(SPH_DIFF)  # found beside the study file
    cfg = tmp_path / "study.toml"
    cfg.write_text(textwrap.dedent(f'''
        [study]
        name = "plugin"
        [[scenes]]
        name = "s"
        domain = [0.0, 1.0]
        functions = [{{ name = "power", p = 2 }}]
        methods = ["sph_diff", "{name}:numpy_sph_diff"]
        eta = [1.5]
        dx = [0.1, 0.05]
        timing = {{ budget_s = 0.001, min_repeats = 2, max_repeats = 3 }}
        '''))
    return cfg


def _run(cfg, out):
    r = CliRunner().invoke(main, ["run", str(cfg), "--out", str(out), "-q"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return sphconv.results.store.read_cases(out)


@pytest.mark.slow
def test_changing_a_plugin_recomputes_its_cases_and_nothing_else(tmp_path):
    name = "plug_recompute_mod"
    cfg = _plugin_study(tmp_path, name)
    out = tmp_path / "out"
    first = _run(cfg, out)
    mine = first[first.method != "sph_diff"]
    assert len(mine) == 2 and (mine.repeats >= 2).all() and (mine.time_s > 0).all()
    ref = first[first.method == "sph_diff"].set_index("dx")
    # the same formula summed in another order: round-off relative to an rmse of ~0.1
    assert np.allclose(mine.set_index("dx").rmse, ref.rmse, rtol=1e-12)
    again = _run(cfg, out)  # nothing changed: the same case ids, from the cache
    assert sorted(again.case_id) == sorted(first.case_id)
    (tmp_path / f"{name}.py").write_text(SPH_DIFF.replace("SCALE = 1.0", "SCALE = 2.0"))
    as_in_a_new_process(name)
    third = _run(cfg, out)
    old = dict(zip(first.method + first.dx.astype(str), first.case_id))
    new = dict(zip(third.method + third.dx.astype(str), third.case_id))
    changed = {k for k in old if old[k] != new[k]}
    assert changed == {f"{name}:numpy_sph_diff{dx}" for dx in ("0.1", "0.05")}
    assert not np.allclose(third[third.method != "sph_diff"].rmse.to_numpy(),
                           mine.rmse.to_numpy())


def test_the_fingerprint_follows_the_source(usermod, tmp_path):
    spec = f"{usermod}:numpy_sph_diff"
    assert is_spec(spec) and not is_spec("kgc") and not is_spec("a:b:c")
    before = source_fingerprint(spec)
    (tmp_path / f"{usermod}.py").write_text(SPH_DIFF + "\n# edited\n")
    source_fingerprint.cache_clear()
    assert source_fingerprint(spec) != before


def test_verify_names_the_particle_where_a_declared_degree_fails(usermod):
    report = check_method(f"{usermod}:liar", dims=(2,))
    assert not report.ok
    fail = [f for f in report.failures if f.check == "reproduction"]
    assert fail and "particle" in fail[0].detail and "tol" in fail[0].detail
    # degree 1 with needs "linear" but the method never flags: the starved check fails too
    assert any(f.check == "starved" for f in report.failures)
    raw = check_method(f"{usermod}:leaky", dims=(1,))
    # it flags a particle of a healthy layout (nodes and jittered) and leaves a finite
    # value there (raw); its constants are still exact
    assert [f.check for f in raw.failures] == ["healthy flags", "healthy flags", "raw outputs"]
    # a huge cond does not widen the bound past COND_CAP: the liar still fails
    inflated = check_method(f"{usermod}:inflated", dims=(1,))
    assert [f.check for f in inflated.failures] == ["reproduction", "reproduction"]
    # a basis method that flags too_few_neighbours only when a particle is alone
    few = check_method(f"{usermod}:few_liar", dims=(2,))
    assert {"starved"} <= {f.check for f in few.failures}


VERIFIED = ["sph", "sph_diff", "kgc", "cgck", "rk1", "rk2", "rk2_solve", "rk3", "rk4",
            "rk1_ig", "rk2_ig"]


@pytest.mark.slow
@pytest.mark.parametrize("method", VERIFIED)
def test_the_builtin_methods_pass_their_own_verification(method):
    # what the README says: every built-in method passes (rk4: the finer 3D lattice;
    # rk5 and rk6 pass too, in 10 s more)
    report = check_method(method)
    assert report.ok, report.text()


def test_the_example_plugin_is_installed_and_listed():
    assert {"cspm", "cspm_numpy"} <= set(entry_point_names())
    r = CliRunner().invoke(main, ["list"])
    assert "\n  cspm " in r.output and "plugin" in r.output


def test_cspm_is_kgc_in_1d_and_not_in_2d():
    # 1D: CSPM's 1x1 normalisation is kgc's correction (round-off apart); 2D lattice:
    # equal inside, different at the corners (the off-diagonal moments it leaves out)
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, 0.05)
    f = (x - 1.0) ** 2
    a, b = (sphconv.gradient(m, x, vol, f, 0.065).grad for m in ("cspm", "kgc"))
    # one formula, summed in another order: round-off of |grad| ~ 2 over ~5 terms
    assert np.allclose(a, b, rtol=1e-12, atol=1e-13)
    x2, vol2 = sphconv.make_particles("nodes", 0.0, 2.0, 0.1, dim=2)
    f2 = (x2[:, 0] - 1.0) ** 2 + (x2[:, 1] - 1.0) ** 2 + (x2[:, 0] - 1.0) * (x2[:, 1] - 1.0)
    a2, b2 = (sphconv.gradient(m, x2, vol2, f2, 0.13).grad for m in ("cspm", "kgc"))
    inside = ((x2 > 0.3) & (x2 < 1.7)).all(axis=1)
    # inside both are exact on the quadratic: round-off of |grad| ~ 3
    assert np.allclose(a2[inside], b2[inside], atol=1e-12)
    corner = (x2 < 0.05).all(axis=1)
    # at the corner CSPM's error is O(dx) = O(0.1): far above round-off
    assert np.abs(a2[corner] - b2[corner]).max() > 1e-3
    n = sphconv.gradient("cspm_numpy", x2, vol2, f2, 0.13).grad
    # NumPy's reduceat and Numba's loop sum the same terms in other orders
    assert np.allclose(n, a2, rtol=1e-12, atol=1e-13)


@pytest.mark.slow
def test_verify_method_passes_the_example_plugin_in_every_dimension():
    r = CliRunner().invoke(main, ["verify-method", "cspm"])
    assert r.exit_code == 0, r.output
    # 3 dims x (2 reproduction + 2 healthy + 2 flag rules + shapes + 3 starved +
    # determinism + raw): 36 findings, all PASS
    assert r.output.count("PASS") == 36 and "FAIL" not in r.output


def test_verify_method_exits_1_on_a_failing_method_and_2_on_a_bad_name(usermod):
    r = CliRunner().invoke(main, ["verify-method", f"{usermod}:liar", "--dim", "1"])
    assert r.exit_code == 1 and "FAIL  reproduction" in r.output
    r = CliRunner().invoke(main, ["verify-method", "nosuch_mod_q:fn"])
    assert r.exit_code == 2 and "no module named" in r.output


def test_a_plugin_refuses_the_1d_policies(usermod):
    from sphconv.api.policy import check_policy

    assert check_policy("nan", f"{usermod}:numpy_sph_diff") is None
    assert "no 'fallback' policy" in check_policy("fallback", f"{usermod}:numpy_sph_diff")


def test_the_plugin_contract_is_in_the_docs():
    doc = Path(sphconv.plugin.contract.__file__).read_text()
    for word in ("degree", "needs", "FLAG_FEW", "NaN", "cell order", "pairs", "Timing"):
        assert word in doc


@pytest.mark.slow
def test_worker_processes_find_a_method_beside_the_study(tmp_path):
    # workers in other processes import the "module:function" themselves
    name = "plug_workers_mod"
    cfg = _plugin_study(tmp_path, name)
    r = CliRunner().invoke(main, ["run", str(cfg), "--out", str(tmp_path / "o"), "-q",
                                  "--executor", "processes", "--jobs", "2"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    df = sphconv.results.store.read_cases(tmp_path / "o")
    assert (df.status != "failed").all(), df.message.tolist()
    mine = df[df.method != "sph_diff"].set_index("dx").rmse.sort_index()
    ref = df[df.method == "sph_diff"].set_index("dx").rmse.sort_index()
    # the same formula summed in another order (as in the in-process test)
    assert np.allclose(mine, ref, rtol=1e-12)


def test_particles_filter_takes_user_names_and_the_file_layout():
    from sphconv.errors import UserError
    from sphconv.run.options import parse_particles_filter

    for text in ("method=mymod:my_method", "method=cspm", "function_name=mymod:wave",
                 "layout=file", "layout=ball", "volumes=shepard"):
        assert parse_particles_filter(text)
    with pytest.raises(UserError, match="did you mean"):
        parse_particles_filter("method=cspn")


def test_verify_method_json_document():
    import json

    r = CliRunner().invoke(main, ["verify-method", "kgc", "--dim", "1", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["method"] == "kgc" and doc["ok"] is True
    assert {f["check"] for f in doc["findings"]} >= {"reproduction", "healthy flags",
                                                     "flag rules", "shapes", "starved",
                                                     "determinism"}
    assert all(set(f) == {"check", "where", "ok", "detail", "skipped"} for f in doc["findings"])


def test_a_one_neighbour_method_returning_nan_fails_the_flag_rules(usermod):
    # sphconv flags its unflagged NaN "overflow"; the check must count that, not pass it
    report = check_method(f"{usermod}:silent_nan", dims=(1,))
    failed = {f.check for f in report.failures}
    assert {"starved", "flag rules"} <= failed
    assert any("overflow" in f.detail for f in report.failures)
