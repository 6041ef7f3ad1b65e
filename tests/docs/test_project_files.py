"""The README starts with its two commands; the licence, the version and the changelog agree
with the code."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import calbench
from calbench.io import schemas

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_starts_with_the_two_commands() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    first_block = re.search(r"```\n(.*?)```", text, flags=re.S)
    assert first_block is not None
    assert text.index("```") < text.index("\n## "), "the commands come before any section"
    assert [line.split()[:2] for line in first_block.group(1).splitlines()] == [
        ["make", "demo"], ["make", "test"]]  # fmt: skip


def test_licence_and_version() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["license"] == "Apache-2.0"
    assert project["version"] == calbench.__version__
    licence = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in licence and "Version 2.0, January 2004" in licence
    assert "END OF TERMS AND CONDITIONS" in licence


def test_the_changelog_records_every_format_and_the_version() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    for name in schemas.SCHEMAS:
        assert f"`{name}`" in text, f"CHANGELOG.md does not record {name}"
    assert f"## {calbench.__version__}" in text
