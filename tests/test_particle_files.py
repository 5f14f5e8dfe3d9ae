"""User particle sets: reading CSV, Parquet and NPZ, every validation failure, and studies on
particle files (a resolution series with computed dx, 2D, a changed file recomputing)."""
import json
import os
import shutil
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import sphconv
from sphconv.cli.main import main
from sphconv.config.load import load_study
from sphconv.errors import ConfigError
from sphconv.particles.files import (MIN_PARTICLES, ROOTS_ENV, file_sha256, load_particles,
                                    resolve)
from sphconv.run.study import expand

RNG = np.random.default_rng(7)


@pytest.fixture(autouse=True)
def _isolated(monkeypatch):
    """Loading a study adds its folder to ROOTS_ENV and sys.path: undone after each test."""
    monkeypatch.delenv(ROOTS_ENV, raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))


def _lattice_2d(n=16, jitter=0.2):
    """n x n nodes of [0, 1]^2, the interior ones jittered (a few hundred particles)."""
    g = np.linspace(0.0, 1.0, n)
    x = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    inner = ((x > 0) & (x < 1)).all(axis=1)
    x[inner] += RNG.uniform(-jitter, jitter, size=(inner.sum(), 2)) * (g[1] - g[0])
    return x


def _write(path, x, vol=None, **extra):
    """x (N,) or (N, d) and optional volumes to ``path`` in the format of its suffix."""
    x = np.asarray(x, dtype=float)
    cols = {c: x[:, k] for k, c in enumerate("xyz"[:x.shape[1]])} if x.ndim == 2 else {"x": x}
    if vol is not None:
        cols["volume"] = vol
    cols.update(extra)
    if path.suffix == ".npz":
        np.savez(path, **cols)
    else:
        df = pd.DataFrame(cols)
        df.to_csv(path, index=False) if path.suffix == ".csv" else df.to_parquet(path)
    return path


# ------------------------------------------------------------------ reading


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".npz"])
def test_formats_round_trip(tmp_path, suffix):
    x1 = RNG.permutation(np.linspace(0.0, 2.0, 21))
    vol = 0.1 + x1 / 100  # distinct: they must follow their particles when sorted
    got, v = load_particles(_write(tmp_path / f"a{suffix}", x1, vol, rho=1.0), dim=1)
    assert np.array_equal(got, np.sort(x1)) and np.array_equal(v, 0.1 + got / 100)  # sorted
    x2 = _lattice_2d()
    got, v = load_particles(_write(tmp_path / f"b{suffix}", x2), dim=2)
    assert v is None and got.shape == (256, 2) and np.array_equal(got, x2)  # 2D: file order
    assert got.flags.c_contiguous


def test_npz_single_array_and_public_name(tmp_path):
    x = _lattice_2d(10)
    np.savez(tmp_path / "p.npz", x=x, volume=np.full(100, 0.01))
    got, v = sphconv.load_particles(tmp_path / "p.npz")
    assert np.array_equal(got, x) and v.shape == (100,)


def _dup(x):
    x = x.copy()
    x[7] = x[3]
    return x


@pytest.mark.parametrize("case, message", [
    ("nan", r"particle 4 \(counting from 0\) has a non-finite coordinate"),
    ("dup", r"particles 3 and 7 \(counting from 0\) are at the same position"),
    ("dim", r"the particles have 2 coordinates \(x, y\) but the scene has dim = 1"),
    ("vol0", "particle 2 has volume 0.0; volumes must be positive and finite"),
    ("few", f"5 particles; a particle set needs at least {MIN_PARTICLES}"),
    ("outside", r"particle 0 at \[-0.5\] is outside the domain on axis 0"),
    ("typo", r"column 'volumes' is not one sphconv reads \(did you mean 'volume'\?\)"),
    ("nox", "the coordinates must be columns x"),
    ("format", "unknown particle file format '.txt'"),
    ("text", "cannot read the values"),
    ("missing", "no such particle file"),
])
def test_validation_failures(tmp_path, case, message):
    x = np.linspace(0.0, 2.0, 11)
    p = tmp_path / "p.csv"
    kw = {"dim": 1}
    if case == "nan":
        x[4] = np.nan
        p = _write(tmp_path / "p.npz", x)  # (pandas writes NaN to CSV as an empty field)
    elif case == "dup":
        _write(p, _dup(_lattice_2d(4)))
        kw = {"dim": 2}
    elif case == "dim":
        _write(p, _lattice_2d(4))
    elif case == "vol0":
        _write(p, x, np.where(np.arange(11) == 2, 0.0, 0.2))
    elif case == "few":
        _write(p, x[:5])
    elif case == "outside":
        x[0] = -0.5
        _write(p, x)
        kw["domain"] = (0.0, 2.0)
    elif case == "typo":
        _write(p, x, volumes=np.ones(11))
    elif case == "nox":
        pd.DataFrame({"y": x}).to_csv(p, index=False)
    elif case == "format":
        p = tmp_path / "p.txt"
        p.write_text("x\n1\n")
    elif case == "text":
        p.write_text("x\n1\nabc\n" + "\n".join("2" for _ in range(10)))
    elif case == "missing":
        p = tmp_path / "nope.csv"
    with pytest.raises(ValueError, match=message) as e:
        load_particles(p, **kw)
    assert str(p) in str(e.value)


# ------------------------------------------------------------------ studies


def _study(layout: str, dim=1, extra="", functions='["power"]', methods='["rk1", "rk2"]'):
    return textwrap.dedent(f"""\
        [study]
        name = "pf"
        [[scenes]]
        name = "s"
        dim = {dim}
        functions = {functions}
        methods = {methods}
        eta = [2.0]
        layout = {layout}
        timing = {{ budget_s = 0 }}
        {extra}
        """)


def _run(cfg, out):
    res = CliRunner().invoke(main, ["run", str(cfg), "--out", str(out), "-q", "--budget", "0"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return json.loads((out / "manifest.json").read_text())


def test_series_of_two_files_with_computed_dx(tmp_path):
    (tmp_path / "data").mkdir()
    _write(tmp_path / "data" / "coarse.npz", np.linspace(0.0, 2.0, 26))
    _write(tmp_path / "data" / "fine.csv", np.linspace(0.0, 2.0, 51))
    cfg = tmp_path / "pf.toml"
    cfg.write_text(_study('{ files = ["data/coarse.npz", "data/fine.csv"] }'))
    scene = load_study(cfg).scenes[0]
    assert scene.dx == (2.0 / 26, 2.0 / 51)  # (domain length / N)^(1/1): the mean spacing
    assert scene.box == ((0.0, 2.0),) and scene.volumes == "voronoi"  # the bounding box
    params = json.loads(scene.layout_params[0])
    assert [f["path"] for f in params["files"]] == ["data/coarse.npz", "data/fine.csv"]
    assert [f["n"] for f in params["files"]] == [26, 51]
    m = _run(cfg, tmp_path / "out")
    df = pd.read_csv(tmp_path / "out" / "cases.csv")
    assert m["n_run"] == 4 and (df["status"].isin(["ok", "roundoff"])).all()
    assert sorted(df["n_particles"].unique()) == [26, 51] and (df["layout"] == "file").all()
    assert df["layout_params"].nunique() == 1  # one series in the analysis and figures
    rk1 = df[df["method"] == "rk1"].sort_values("dx")
    assert rk1["rmse"].iloc[0] < rk1["rmse"].iloc[1]  # the finer file has the smaller error
    assert (df["n_face"] > 0).all() and (df["n_interior"] > 0).all()  # the domain's faces


def test_changed_file_recomputes_and_the_key_ignores_the_checkout(tmp_path):
    src = tmp_path / "a"
    src.mkdir()
    _write(src / "p.npz", np.linspace(0.0, 2.0, 41))
    cfg = src / "pf.toml"
    cfg.write_text(_study('{ file = "p.npz" }', methods='["rk1"]'))
    out = tmp_path / "out"
    assert _run(cfg, out)["n_run"] == 1
    m = _run(cfg, out)
    assert (m["n_run"], m["n_cached"]) == (0, 1)
    ids = {c.key("v") for _, c in expand(load_study(cfg))[0]}
    copy = tmp_path / "elsewhere" / "b"
    shutil.copytree(src, copy)  # the same study and file in another place: the same keys
    assert {c.key("v") for _, c in expand(load_study(copy / "pf.toml"))[0]} == ids
    x = np.linspace(0.0, 2.0, 41)
    x[1:-1] += 0.01  # moved particles: a new file, a new case
    _write(src / "p.npz", x)
    m = _run(cfg, out)
    assert (m["n_run"], m["n_cached"]) == (1, 0)
    assert {c.key("v") for _, c in expand(load_study(cfg))[0]}.isdisjoint(ids)


def test_2d_file_with_volumes_and_given_dx(tmp_path):
    x = _lattice_2d(16)
    _write(tmp_path / "p.csv", x, np.full(len(x), 1.0 / len(x)), rho=1000.0)
    cfg = tmp_path / "pf.toml"
    linear = '[{ name = "mono", terms = [[1.0, 1, 0], [-2.0, 0, 1]] }]'
    cfg.write_text(_study('{ file = "p.csv" }', dim=2, functions=linear,
                          extra="dx = [0.0666]\ndomain = [0.0, 1.0]"))
    scene = load_study(cfg).scenes[0]
    assert scene.dx == (0.0666,) and scene.volumes == "file"
    _run(cfg, tmp_path / "out")
    df = pd.read_csv(tmp_path / "out" / "cases.csv")
    assert (df["n_particles"] == 256).all() and (df["volumes"] == "file").all()
    # rk1 and rk2 reproduce a linear function on any particles and volumes: round-off
    # only (1e-12 is some 1e3 times the round-off of gradients of size 2 at h = 0.13)
    assert (df["rmse"] < 1e-12).all() and (df["n_face"] > 0).all()


@pytest.mark.parametrize("layout, extra, key, message", [
    ('{ file = "p.csv", files = ["p.csv"] }', "", "scenes[0].layout", "one of them"),
    ('{ path = "p.csv" }', "", "scenes[0].layout.path", "allowed: file, files"),
    ('{ file = "nope.csv" }', "", "scenes[0].layout.file", "no such particle file"),
    ('{ files = ["p.csv", "q.csv"] }', "dx = [0.1]", "scenes[0].dx", "2 particle files"),
    ('{ files = ["p.csv", "p2.csv"] }', "", "scenes[0].dx", "the same dx"),
    ('{ files = ["p.csv", "v.csv"] }', "", "scenes[0].layout", "some of the files hold volumes"),
    ('{ file = "p.csv" }', "domain = [0.5, 2.0]", "scenes[0].layout.file", "outside the domain"),
    ('{ file = "p.csv" }', 2, "scenes[0].layout.file", "but the scene has dim = 2"),
    ('{ file = "p.csv" }', "dx = { start = 0.1, levels = 2 }", "scenes[0].dx", "one spacing"),
])
def test_study_errors_name_the_key(tmp_path, layout, extra, key, message):
    x = np.linspace(0.0, 2.0, 11)
    _write(tmp_path / "p.csv", x)
    _write(tmp_path / "p2.csv", x + 0.0)  # the same N: the same mean spacing
    _write(tmp_path / "q.csv", np.linspace(0.0, 2.0, 21))
    _write(tmp_path / "v.csv", np.linspace(0.0, 2.0, 21), np.full(21, 0.1))
    cfg = tmp_path / "pf.toml"
    cfg.write_text(_study(layout, extra=extra) if extra != 2 else _study(layout, dim=2))
    with pytest.raises(ConfigError) as e:
        load_study(cfg)
    assert f"{key}:" in str(e.value) and message in str(e.value), str(e.value)


def test_a_worker_finds_the_file_from_another_folder(tmp_path, monkeypatch):
    """What a worker process does: the study's folder is in the environment (set when the
    study loaded), the working directory is elsewhere; a changed file is refused."""
    folder = tmp_path / "study"
    folder.mkdir()
    p = _write(folder / "p.npz", np.linspace(0.0, 2.0, 11))
    sha = file_sha256(p)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(ROOTS_ENV, os.pathsep.join(["/nonexistent", str(folder)]))
    assert resolve("p.npz", sha) == folder / "p.npz"
    with pytest.raises(ValueError, match="changed since the study was loaded"):
        resolve("p.npz", "0" * 16)
    monkeypatch.setenv(ROOTS_ENV, "")
    with pytest.raises(ValueError, match="'p.npz' not found"):
        resolve("p.npz", sha)
