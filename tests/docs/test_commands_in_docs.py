"""Every `calbench ...` command line shown in README.md and docs/ names a command that exists,
with options that command takes (docs/command-line.md is generated and checked on its own)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.main import get_command

import calbench.cli as cli

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted(
    [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")],
)
GENERATED = {ROOT / "docs" / "command-line.md"}
# commands that the docs may name before they land (the server's)
PENDING: set[str] = set()


def command_lines(page: Path) -> list[str]:
    """The `calbench ...` lines of the page's code blocks, continuation lines joined."""
    out = []
    for block in re.findall(r"^```[a-z]*\n(.*?)^```", page.read_text(encoding="utf-8"),
                            flags=re.S | re.M):  # fmt: skip
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            line = line.strip().removeprefix("$ ")
            line = re.sub(r"^(\w+=\S+\s+)+", "", line)  # VAR=value before the command
            if line.startswith("calbench ") or line.startswith(".venv/bin/calbench "):
                out.append(line.split("#")[0].split("(")[0].strip())
    return out


def resolve(words: list[str]) -> tuple[object, list[str]]:
    """The deepest command the words name, and the words naming it."""
    cli._register_commands()
    cmd: object = get_command(cli.app)
    path: list[str] = []
    for word in words:
        sub = getattr(cmd, "commands", {}).get(word)
        if sub is None:
            break
        cmd, path = sub, [*path, word]
    return cmd, path


def options_of(cmd: object) -> set[str]:
    """Its declared options, and those its help text names (the stereo command reads --left
    and --right itself)."""
    names = {"--help", *re.findall(r"--[a-z][a-z-]*", getattr(cmd, "help", None) or "")}
    for param in getattr(cmd, "params", []):
        names.update(o for o in (*param.opts, *param.secondary_opts) if o.startswith("-"))
    return names


def problems(line: str) -> list[str]:
    """What is wrong with one documented command line: an unknown command or option."""
    words = [w.strip("[]") for w in line.split()[1:]]
    if words and words[0] in PENDING:
        return []
    cmd, path = resolve(words)
    if getattr(cmd, "commands", None) and "--version" not in words and "--help" not in words:
        return [f"{line!r}: no command {' '.join(words[: len(path) + 1])!r}"]
    known = options_of(cmd)
    return [
        f"{line!r}: {' '.join(path)} has no option {word.split('=')[0]}"
        for word in words[len(path):]
        if word.startswith("--") and word.split("=")[0] not in known
    ]


@pytest.mark.parametrize(
    "page", [p for p in PAGES if p not in GENERATED], ids=lambda p: str(p.relative_to(ROOT))
)
def test_commands_in_the_docs_exist_with_their_options(page: Path) -> None:
    bad = [problem for line in command_lines(page) for problem in problems(line)]
    assert not bad, "; ".join(bad)


def test_the_check_finds_what_is_wrong() -> None:
    lines = command_lines(ROOT / "docs" / "technician-guide.md")
    assert any(line.startswith("calbench calibrate stereo --board dotgrid") for line in lines)
    assert problems("calbench calibrate stereo --left a.png --right b.png --out s.json") == []
    assert problems("calbench calibrate stereo --bogus 1")
    assert problems("calbench calibrate nothing --out x")
