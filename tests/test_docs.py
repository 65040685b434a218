"""The project's docs: every docs/design.md#anchor cited in code or docs exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "docs" / "design.md"
CITED_IN = ("biped_dcm", "tests", "scripts", "mjcf", "scenarios", "README.md", "docs")
CITATION = re.compile(r"design\.md#([A-Za-z0-9_-]+)")


def anchors(markdown: str) -> set[str]:
    """GitHub-style heading slugs and explicit ``<a id="...">`` anchors of a Markdown text."""
    found = set(re.findall(r'<a id="([^"]+)"></a>', markdown))
    for heading in re.findall(r"^#{1,6} +(.+?) *$", markdown, flags=re.MULTILINE):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        found.add(slug)
    return found


def cited_anchors() -> dict[str, set[str]]:
    """``{anchor: files citing it}`` over the project's sources and docs."""
    cited: dict[str, set[str]] = {}
    for entry in CITED_IN:
        path = ROOT / entry
        files = [path] if path.is_file() else path.rglob("*")
        for f in files:
            if f.suffix not in {".py", ".md", ".toml", ".xml"} or "__pycache__" in f.parts:
                continue
            if f == Path(__file__).resolve():
                continue
            for anchor in CITATION.findall(f.read_text(encoding="utf-8")):
                cited.setdefault(anchor, set()).add(str(f.relative_to(ROOT)))
    return cited


def test_cited_design_anchors_exist():
    """Each docs/design.md#anchor named anywhere in the project is a heading or an id there."""
    have = anchors(DESIGN.read_text(encoding="utf-8"))
    cited = cited_anchors()
    assert len(cited) >= 8, cited
    missing = {a: sorted(files) for a, files in cited.items() if a not in have}
    assert not missing, missing


def test_no_notes_outside_the_project_are_cited():
    """Code and docs cite the project's own docs, not notes that are not part of it."""
    # The names of outside notes, spelt in pieces so that this file does not itself
    # contain what it looks for.
    words = ("S" + "PEC", "the " + "brief", "design " + "notes")
    pattern = re.compile(r"\b" + words[0] + r"\b|" + "|".join(words[1:]))
    hits = []
    for entry in CITED_IN:
        path = ROOT / entry
        files = [path] if path.is_file() else path.rglob("*")
        for f in files:
            if f.suffix in {".py", ".md", ".toml", ".xml"} and "__pycache__" not in f.parts:
                for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
                    if pattern.search(line) and f != Path(__file__).resolve():
                        hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, hits


#: A Markdown link to a file of the project: ``[text](target)`` (not a web address).
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_markdown_links_reach_a_file_and_its_heading():
    """Every relative link in the README and docs/ names a file that exists and, where it
    has an ``#anchor``, a heading of that file (links are relative to the linking file)."""
    pages = [ROOT / "README.md", ROOT / "scenarios" / "README.md", ROOT / "mjcf" / "README.md"]
    pages += sorted((ROOT / "docs").glob("*.md"))
    broken, checked = [], 0
    for page in pages:
        if not page.exists():
            continue
        for target in LINK.findall(page.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("mailto:"):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            checked += 1
            if not dest.exists():
                broken.append(f"{page.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md":
                if anchor not in anchors(dest.read_text(encoding="utf-8")):
                    broken.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert checked >= 10, checked
    assert not broken, broken
