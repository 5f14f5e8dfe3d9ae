"""Fuzz of the study loader: any document is a valid study of bounded size or a
ConfigError with a message, never another exception, a hang or unbounded memory.

Documents are a valid study with random edits: a known key (or a new one) set to a
random value -- the right type or a wrong one, huge, tiny, subnormal, NaN, inf,
nested junk -- or deleted.  Hypothesis runs derandomized (the same examples on every
run), a bounded number of them, each under a watchdog; a handful go through the
command line as well.  The size bound is checked on every valid study: its case
count is under sphconv.limits.MAX_ROWS before ``expand`` builds it, and equals what
``expand`` builds.  The absurd sizes of issue 12 also run in a subprocess whose
address space is capped (RLIMIT_AS), so that an allocation without bound fails
there instead of exhausting the machine.
"""
import copy
import math
import signal
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings, strategies as st

from sphconv.cli.main import main
from sphconv.config.load import parse_study
from sphconv.errors import ConfigError
from sphconv.limits import MAX_INTERVALS, MAX_ROWS
from sphconv.config.sizes import scene_rows
from sphconv.run.study import expand
from toml_text import toml_document

ROOT = Path(__file__).resolve().parent.parent

BASE = {
    "study": {"name": "fuzz"},
    "scenes": [{"name": "s", "functions": [{"name": "power", "p": 2}],
                "methods": ["kgc", "rk2"], "eta": [1.0, 2.0],
                "dx": {"start": 0.1, "ratio": 0.5, "levels": 3}}],
}

#: Where an edit lands: every key of the study file, at every level, and a few that
#: do not exist (an unknown key must be named, never ignored).
PATHS = [
    ("study",), ("study", "name"), ("study", "out"), ("study", "zzz"), ("defaults",),
    ("defaults", "timing"), ("defaults", "kappa"), ("defaults", "layout"),
    ("defaults", "name"), ("defaults", "dx"), ("run",), ("run", "jobs"), ("run", "retries"),
    ("run", "executor"), ("run", "zzz"), ("scenes",), ("scenes", 0), ("scenes", 1),
    *[("scenes", 0, k) for k in (
        "name", "title", "functions", "methods", "eta", "dx", "domain", "layout", "jitter",
        "base", "ratio", "gap", "seeds", "kernel", "kappa", "volumes", "cond_limit",
        "singular", "timing", "figures", "expect", "zzz")],
    ("scenes", 0, "functions", 0), ("scenes", 0, "functions", 0, "name"),
    ("scenes", 0, "functions", 0, "p"), ("scenes", 0, "functions", 0, "coeffs"),
    ("scenes", 0, "functions", 0, "zzz"), ("scenes", 0, "methods", 0), ("scenes", 0, "eta", 1),
    ("scenes", 0, "dx", "start"), ("scenes", 0, "dx", "ratio"), ("scenes", 0, "dx", "levels"),
    ("scenes", 0, "dx", "zzz"), ("scenes", 0, "domain", 0), ("scenes", 0, "domain", 1),
    ("scenes", 0, "timing", "budget_s"), ("scenes", 0, "timing", "min_repeats"),
    ("scenes", 0, "timing", "max_repeats"), ("scenes", 0, "timing", "zzz"),
    ("scenes", 0, "expect", 0), ("scenes", 0, "expect", 0, "kind"),
    ("scenes", 0, "expect", 0, "select"), ("scenes", 0, "figures", 0),
]

NAMES = ["power", "poly", "sin", "tanh", "kgc", "rk2", "rk6", "sph", "cubic_spline",
         "gaussian", "nodes", "cells", "jittered", "graded", "random", "pinched", "uniform",
         "voronoi", "nan", "fallback", "lstsq", "rmse_dx", "slope", "exact", "s", "", " ",
         "processes", "dask"]
EDGE_FLOATS = [0.0, -0.0, 5e-324, 1e-310, 1e-300, 1e-12, 0.05, 0.1, 0.5, 1.0, 2.0, 2.0 ** 31,
               1e15, 1e300, 1.7e308, -1e308, math.nan, math.inf, -math.inf]
EDGE_INTS = [0, 1, 2, 3, 100, 101, 2 ** 31, 2 ** 53 + 1, 10 ** 12, 2 ** 63 - 1, -1, -(2 ** 63)]

_numbers = st.one_of(st.sampled_from(EDGE_FLOATS), st.sampled_from(EDGE_INTS),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.integers(-(2 ** 63), 2 ** 63 - 1))
_scalars = st.one_of(
    st.booleans(), _numbers, st.sampled_from(NAMES),
    st.text(st.characters(min_codepoint=32, max_codepoint=0xFFFF, exclude_categories=("Cs",)),
            max_size=8))
_junk = st.recursive(
    _scalars, lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from(["name", "start", "levels", "kind", "p", "zzz", "a"]),
                        inner, max_size=3)),
    max_leaves=8)
# Mostly values of the right shape (numbers, lists of numbers or names, dx rules), so
# that edits reach the size checks behind the type checks; junk for the rest.
_values = st.one_of(
    _numbers, st.lists(st.one_of(_numbers, st.sampled_from(NAMES)), max_size=4),
    st.sampled_from(NAMES),
    st.fixed_dictionaries({"start": _numbers, "levels": _numbers}, optional={"ratio": _numbers}),
    _junk)
_edits = st.lists(st.tuples(st.sampled_from(PATHS), st.booleans(), _values), max_size=4)


def _apply(doc, path, delete, value):
    """Set (or delete) ``path`` in ``doc``; an edit whose parents another edit replaced
    by a scalar is skipped, a missing parent table is created."""
    node = doc
    for part in path[:-1]:
        if isinstance(node, dict) and isinstance(part, str):
            node = node.setdefault(part, {})
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return
    last = path[-1]
    if isinstance(node, dict) and isinstance(last, str):
        if delete:
            node.pop(last, None)
        else:
            node[last] = value
    elif isinstance(node, list) and isinstance(last, int):
        if delete and last < len(node):
            del node[last]
        elif not delete:
            node[last if last < len(node) else len(node):last + 1] = [value]


def document(edits) -> str:
    doc = copy.deepcopy(BASE)
    for path, delete, value in edits:
        _apply(doc, path, delete, value)
    return toml_document(doc)


@contextmanager
def watchdog(seconds):
    """Fail (TimeoutError) instead of hanging when the body outlasts ``seconds``."""
    def expired(signum, frame):
        raise TimeoutError(f"the loader took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def check_loads(text: str) -> None:
    """The property: a study of bounded size, or a ConfigError naming the file."""
    try:
        study = parse_study(text, "fuzz.toml")
    except ConfigError as e:
        msg = str(e)
        assert msg.startswith("fuzz.toml: ") and len(msg) > len("fuzz.toml: ") + 8, msg
        return
    rows = sum(math.prod(scene_rows(s).values()) for s in study.scenes)
    assert rows <= MAX_ROWS  # counted before anything is expanded
    expanded, unique = expand(study)
    assert len(expanded) == rows
    assert all(c.n_particles <= MAX_INTERVALS + 1 for c in unique)


# A second per example: parsing and expanding a small study takes milliseconds; the
# first example also imports the registries.  The 1000 examples take about 5 s.
FUZZ = settings(derandomize=True, max_examples=1000, deadline=1000, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def test_the_base_document_is_a_valid_study():
    study = parse_study(document([]), "fuzz.toml")  # the fuzz starts from a valid study
    assert len(expand(study)[0]) == 2 * 2 * 3


@FUZZ
@given(_edits)
def test_any_document_is_a_bounded_study_or_a_config_error(edits):
    with watchdog(5.0):
        check_loads(document(edits))


@settings(FUZZ, max_examples=20)
@given(_edits.filter(lambda e: len(e) > 0))
def test_bad_documents_exit_2_through_the_command_line(edits):
    text = document(edits)
    try:
        parse_study(text, "f.toml")
    except ConfigError:
        pass
    else:
        return  # a valid study: the loader property above covers it
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "f.toml"
        cfg.write_text(text, encoding="utf-8")
        with watchdog(10.0):
            res = CliRunner().invoke(main, ["run", str(cfg), "--dry-run", "--out",
                                            str(Path(tmp) / "out")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and f"{cfg}: " in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


#: The absurd sizes of issue 12, each a ConfigError at once naming the key: dx rules
#: of 10^18 levels or underflowing spacings, domains whose length overflows,
#: subnormal spacings, products of lists beyond the case cap, unbounded repeats and
#: powers, supports that overflow.  (scene settings, the key the error names)
ABSURD = [
    ({"dx": {"start": 0.1, "ratio": 0.5, "levels": 10 ** 18}}, "scenes[0].dx.levels"),
    ({"dx": {"start": 0.1, "ratio": 0.5, "levels": 60}}, "scenes[0].dx.levels"),
    ({"dx": {"start": 0.1, "ratio": 1e-200, "levels": 3}}, "scenes[0].dx.levels"),
    ({"dx": [5e-324]}, "scenes[0].dx[0]"), ({"dx": [0.1, 1e-300]}, "scenes[0].dx[1]"),
    ({"domain": [-1e308, 1e308]}, "scenes[0].domain"),
    ({"layout": "random", "seeds": list(range(20000))}, "scenes[0]"),
    ({"eta": [1.0 + k for k in range(20000)]}, "scenes[0]"),
    ({"timing": {"min_repeats": 10 ** 15, "max_repeats": 10 ** 15}},
     "scenes[0].timing.min_repeats"),
    ({"functions": [{"name": "power", "p": 10 ** 15}]}, "scenes[0].functions[0].p"),
    ({"eta": [1e308], "kappa": 100.0}, "scenes[0].eta[0]"),
    ({"layout": "graded", "ratio": 1e300}, "scenes[0].dx.start"),
]


def test_absurd_sizes_fail_fast_in_bounded_memory():
    code = f"""
import copy, resource, sys
sys.path.insert(0, {str(ROOT / 'tests')!r})
from sphconv.config.load import parse_study
from sphconv.errors import ConfigError
from test_config_fuzz import ABSURD, BASE, toml_document
resource.setrlimit(resource.RLIMIT_AS, (2 ** 30, 2 ** 30))  # 1 GiB; the imports take ~350 MB
for settings, key in ABSURD:
    doc = copy.deepcopy(BASE)
    doc["scenes"][0].update(settings)
    try:
        parse_study(toml_document(doc), "absurd.toml")
    except ConfigError as e:
        print(e)
    else:
        sys.exit(f"{{settings!r:.60}} was accepted")
"""
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == len(ABSURD), done.stdout
    for (_, key), line in zip(ABSURD, lines):
        assert line.startswith(f"absurd.toml: {key}: "), line
