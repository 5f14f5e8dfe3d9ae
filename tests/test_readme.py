"""The generated blocks of README.md and of the pages in docs/ show exactly the committed
files in results/ and the code they are generated from (so a number in the
documentation cannot drift from the run that produced it); the README stays short,
names the two commands, and every section the long README had lives on in docs/."""
import re
from pathlib import Path

import pytest

from tools.readme import (BLOCKS, CODE_BLOCKS, DERIVED_BLOCKS, README, block, block_names,
                            generated, pages)

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"

#: Every heading of the README before it was cut down (issue 22; taken from README.md
#: at commit 21bc6a8, leaving out its title, its table of contents and the headings
#: inside code and generated blocks).  Each must be a heading of some page of docs/.
OLD_README_HEADINGS = [
    "What it computes",
    "Using it",
    "Install and first run, from the package",
    "What a run writes",
    "Comparing and merging results folders",
    "Configuration reference",
    "Figures",
    "Claims",
    "How slopes are fitted",
    "Bring your own method, function or particles",
    "Your own gradient method",
    "Your own test function",
    "Your own particles",
    "The worked example: CSPM as a plugin",
    "Reproduction report",
    "In two and three dimensions",
    "2D",
    "3D",
    "Stability matrix",
    "Performance",
    "Reliability",
    "Running on a cluster",
    "License",
    "Design and conventions",
]


def _headings(text):
    """The headings of a Markdown page outside code fences, section numbers dropped."""
    out, fence = [], False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        elif not fence and (m := re.match(r"#+ (.*)", line)):
            out.append(re.sub(r"^\d+(\.\d+)*\.?\s+", "", m.group(1)).strip())
    return out


@pytest.mark.parametrize("page", pages())
def test_every_block_of_every_page_is_what_would_be_generated(page):
    text = (ROOT / page).read_text()
    declared = {n for p, n in (*BLOCKS, *CODE_BLOCKS, *DERIVED_BLOCKS) if p == page}
    found = block_names(text)
    assert sorted(found) == sorted(set(found)), f"{page}: a block appears twice"
    assert set(found) == declared, (
        f"{page}: blocks {sorted(set(found) ^ declared)} are declared in tools/readme.py "
        "but not in the page, or the other way round")
    for name in found:
        want = generated(page, name, ROOT)
        assert want is not None, f"{page}: the source of block {name!r} is not committed"
        assert block(text, name) == want, (
            f"{page}: block {name!r} is stale: run `python -m tools.readme`")


def test_no_page_outside_the_declared_ones_has_a_block():
    for path in [ROOT / README, *sorted(DOCS.glob("*.md"))]:
        rel = path.relative_to(ROOT).as_posix()
        if rel not in pages():
            assert block_names(path.read_text()) == [], f"{rel} has undeclared blocks"


def test_the_headline_table_holds_every_dimension():
    body = block((ROOT / README).read_text(), "headline-slopes")
    assert body.startswith("| method | eta | 1D | 2D | 3D |")
    assert "| rk2 | 2 |" in body and "| rk1 | 2 |" in body


def test_readme_is_short_and_names_the_two_commands():
    text = (ROOT / README).read_text()
    assert len(text.splitlines()) <= 260
    assert "make paper" in text and "make test" in text


def test_every_old_readme_section_lives_on_in_docs():
    headings = set()
    for path in DOCS.glob("*.md"):
        headings.update(_headings(path.read_text()))
    missing = [h for h in OLD_README_HEADINGS if h not in headings]
    assert not missing, f"sections of the old README missing from docs/: {missing}"


#: What a citation of a path outside the repository looks like: the paper notes the
#: conventions were restated from, a sibling folder, a machine's absolute paths.
#: Each pattern is written here in two pieces, so that this file, which must name them,
#: does not itself cite what it forbids (a checker reading it as text would flag it).
OUTSIDE = tuple(a + b for a, b in (("../", "shared"), ("NOTES", "-nd"), ("NOTES", "-operators"),
                                    ("NOTES", ".md"), ("/wo", "rk/"), ("/ho", "me/")))
_SHARED, _NOTES_ND = OUTSIDE[0], OUTSIDE[1]
#: Text files of the repository (the rest is data: Parquet tables, PNG and PDF figures).
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".json", ".csv", ".cfg", ".ini", ".yml",
                 ".yaml", ".sh", ""}
SKIP_DIRS = {".git", ".venv", "_build", "__pycache__", ".pytest_cache", ".hypothesis",
             "cache", ".lock"}


def _files(root: Path):
    """The files git tracks below ``root`` (what a clone holds), or every file when
    ``root`` is not a git checkout (the negative control's folder)."""
    import subprocess

    if (root / ".git").exists():
        out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True,
                             check=True).stdout.decode()
        return [root / p for p in out.split("\0") if p]
    return list(root.rglob("*"))


def outside_citations(root: Path) -> list[str]:
    """``path: citation`` for every text file below ``root`` that cites a path outside
    the repository."""
    found = []
    for path in sorted(_files(root)):
        rel = path.relative_to(root)
        if not path.is_file() or SKIP_DIRS & set(rel.parts) or path.suffix not in TEXT_SUFFIXES:
            continue
        text = path.read_text(errors="replace")
        found += [f"{rel}: {bad}" for bad in OUTSIDE if bad in text]
    return found


def test_no_file_cites_a_path_outside_the_repository():
    """README, docs, code, tests, configs, results (their manifests hold the study text)
    and the Makefile: none cites the notes outside the repository or a machine path."""
    found = outside_citations(ROOT)
    assert not found, "citations of paths outside the repository:\n" + "\n".join(found)


def test_the_citation_check_can_fail(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "page.md").write_text(f"as {_SHARED}/paper/{_NOTES_ND}.md says")
    (tmp_path / "ok.py").write_text("# docs/conventions.md, 11.3\n")
    (tmp_path / "table.parquet").write_bytes(_SHARED.encode())  # data, not read
    assert outside_citations(tmp_path) == [f"docs/page.md: {_SHARED}", f"docs/page.md: {_NOTES_ND}"]


def _slug(heading):
    """The anchor GitHub (and myst-parser's myst_heading_anchors) gives a heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def test_readme_links_into_docs_resolve():
    """The docs pages' own links are checked by the Sphinx build (`make docs`, -W); the
    README is not part of the site, so its links are checked here."""
    text = (ROOT / README).read_text()
    links = re.findall(r"\]\(((?:docs/)?[\w./-]+\.md)(?:#([\w-]+))?\)", text)
    assert links
    for rel, anchor in links:
        path = ROOT / rel
        assert path.exists(), f"README.md links to {rel}, which does not exist"
        if anchor:
            raw = [m.group(1) for m in re.finditer(r"^#+ (.*)$", path.read_text(), re.M)]
            assert anchor in {_slug(h) for h in raw}, f"README.md: no heading #{anchor} in {rel}"
