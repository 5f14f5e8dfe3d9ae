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
        f"{page}: blocks {sorted(set(found) ^ declared)} are declared in sphconv/readme.py "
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


def test_docs_cite_nothing_outside_the_repository():
    for path in [ROOT / README, *sorted(DOCS.glob("*.md"))]:
        text = path.read_text()
        for bad in ("../shared", "NOTES-nd", "NOTES-operators", "NOTES.md", "/work/", "/home/"):
            assert bad not in text, f"{path.name} cites {bad!r}, outside the repository"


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
