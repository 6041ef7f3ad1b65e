"""Every relative link in README.md, CHANGELOG.md and docs/ resolves to a file or folder inside
the repository (and an anchor into a Markdown page names one of its headings); no page sends
the reader outside the repository by a relative path."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted([ROOT / "README.md", ROOT / "CHANGELOG.md", *(ROOT / "docs").rglob("*.md")])
# pages that other engineers are writing now: a link to one is allowed while it is absent
PENDING: set[Path] = set()

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```.*?^```", flags=re.S | re.M)
COMMENT = re.compile(r"<!--.*?-->", flags=re.S)
EXTERNAL = ("http://", "https://", "mailto:")


def links(page: Path) -> list[str]:
    text = COMMENT.sub("", FENCE.sub("", page.read_text(encoding="utf-8")))
    text = re.sub(r"`[^`\n]*`", "", text)  # inline code is not a link
    return LINK.findall(text)


def slug(heading: str) -> str:
    """The anchor a code host gives a heading (GitHub's rule)."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    return {slug(h) for h in re.findall(r"^#{1,6}\s+(.*)$", text, flags=re.M)}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve_inside_the_repository(page: Path) -> None:
    bad = []
    for target in links(page):
        if target.startswith(EXTERNAL):
            continue
        path_part, _, anchor = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        if not dest.is_relative_to(ROOT):
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            if dest not in PENDING:
                bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target}: no heading '{anchor}' in {dest.name}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


def test_no_page_cites_the_design_documents_outside_the_repository() -> None:
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for name in ("shared/FORMATS.md", "shared/DESIGN.md", "shared/STYLE.md", "shared/seeds"):
            assert name not in text, f"{page.relative_to(ROOT)} cites {name}"


def test_the_io_modules_cite_the_formats_page_in_the_repository() -> None:
    for module in sorted((ROOT / "backend" / "calbench" / "io").glob("*.py")):
        text = module.read_text(encoding="utf-8")
        assert "shared/FORMATS.md" not in text, f"{module.name} cites shared/FORMATS.md"


def test_the_link_finder_finds_links() -> None:
    assert "formats.md" in links(ROOT / "docs" / "index.md")
    assert slug("Robot model: `calbench/robot@1`") == "robot-model-calbenchrobot1"
