"""Every link of README.md and docs/*.md that points inside the repository resolves: the
file exists, and a ``#anchor`` names a heading of that file (GitHub's anchors: lower
case, punctuation dropped, spaces to hyphens, ``-1``, ``-2`` for repeated headings).
Headings and links inside fenced code blocks do not count."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def prose_lines(text: str) -> list[str]:
    """The lines of a Markdown text outside fenced code blocks."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            out.append(line)
    return out


def slug(heading: str) -> str:
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    found = set()
    for line in prose_lines(path.read_text()):
        m = re.match(r"#{1,6} (.+)", line)
        if not m:
            continue
        base = slug(m.group(1))
        n = seen.get(base, 0)
        seen[base] = n + 1
        found.add(base if n == 0 else f"{base}-{n}")
    return found


def links(path: Path) -> list[str]:
    return [m.group(1) for line in prose_lines(path.read_text()) for m in LINK.finditer(line)]


def test_slug_follows_github():
    assert slug("The planners (`baselines/`)") == "the-planners-baselines"
    assert slug("Gymnasium (one centralised controller for all UAVs)") == (
        "gymnasium-one-centralised-controller-for-all-uavs")
    assert slug("Where the paper is garbled, and what we decided") == (
        "where-the-paper-is-garbled-and-what-we-decided")


def test_reader_sees_links_and_skips_code(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("# Top\n[a](#top) [b](other.md#x)\n```\n# not a heading [c](#no)\n```\n"
                    "## Top\n")
    assert links(page) == ["#top", "other.md#x"]
    assert anchors(page) == {"top", "top-1"}


def test_docs_exist_and_readme_links_them():
    assert len(PAGES) > 1
    linked = {t.split("#")[0] for t in links(ROOT / "README.md")}
    for page in PAGES[1:]:
        assert f"docs/{page.name}" in linked, page.name


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_internal_links_resolve(page):
    broken = []
    for target in links(page):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert broken == []


def test_readme_is_a_front_page():
    assert len((ROOT / "README.md").read_text()) <= 16_000
