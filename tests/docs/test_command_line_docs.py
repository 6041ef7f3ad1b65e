"""docs/command-line.md is the command line's own help, and `calbench --version` its version."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import calbench

ROOT = Path(__file__).resolve().parents[2]


def generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "command_line_docs", ROOT / "scripts" / "command_line_docs.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_calbench(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, TERMINAL_WIDTH="100", NO_COLOR="1", COLUMNS="100")
    env.pop("FORCE_COLOR", None)
    code = "import sys; from calbench.cli import main; main(sys.argv[1:])"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env, timeout=120)  # fmt: skip


def run_generator(*args: str) -> subprocess.CompletedProcess[str]:
    """The generator in a fresh process, as `make docs` runs it (the order of the commands
    depends on which of their modules were imported first)."""
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "command_line_docs.py"), *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def test_the_page_is_up_to_date() -> None:
    got = run_generator("--check")
    assert got.returncode == 0, (
        "docs/command-line.md is out of date: run `.venv/bin/python scripts/command_line_docs.py`"
        f" ({got.stderr.strip()})"
    )


def test_every_command_has_its_section() -> None:
    """(The --check above holds the whole page, sections and order included.)"""
    page = (ROOT / "docs" / "command-line.md").read_text(encoding="utf-8")
    titles = re.findall(r"^## `(calbench[^`]*)`$", page, flags=re.M)
    assert len(titles) == len(set(titles))
    assert {"calbench", "calbench calibrate intrinsics", "calbench calibrate stereo",
            "calbench calibrate kinematic", "calbench sim dataset",
            "calbench serve", "calbench demo"} <= set(titles)  # fmt: skip
    for title in titles:
        assert f"```\n$ {title} --help\n Usage: {title} " in page
    assert {"calbench calibrate intrinsics", "calbench calibrate stereo",
            "calbench calibrate kinematic", "calbench sim dataset"} <= set(titles)  # fmt: skip


def test_the_generator_renders_help_in_process() -> None:
    text = generator().help_text(["calibrate", "intrinsics"])
    assert text.lstrip().startswith("Usage: calbench calibrate intrinsics")
    assert "--square" in text


def test_the_page_matches_a_real_process() -> None:
    """The in-process help of the generator is what a separate `calbench` process prints."""
    page = (ROOT / "docs" / "command-line.md").read_text(encoding="utf-8")
    for path in (["calibrate", "stereo", "--help"],):
        got = run_calbench(*path)
        assert got.returncode == 0, got.stderr
        title = " ".join(["calbench", *path[:-1]])
        block = page.split(f"## `{title}`\n\n```\n$ {title} --help\n", 1)[1].split("\n```", 1)[0]
        lines = [line.rstrip() for line in got.stdout.splitlines()]
        assert "\n".join(lines).strip("\n") == block


def test_version() -> None:
    got = run_calbench("--version")
    assert got.returncode == 0, got.stderr
    assert got.stdout == f"calbench {calbench.__version__}\n"
    assert re.fullmatch(r"\d+\.\d+\.\d+", calbench.__version__)
