"""Write docs/command-line.md from the command line's own `--help` texts.

    .venv/bin/python scripts/command_line_docs.py            # rewrite docs/command-line.md
    .venv/bin/python scripts/command_line_docs.py --check    # exit 1 if it is out of date
    .venv/bin/python scripts/command_line_docs.py --list     # the command paths, one a line

Every command and group of `calbench` (hidden ones left out) is run with `--help` in this
process, at a fixed width of 100 columns and without colour, exactly as a user's terminal of
that width shows it. Run it in a fresh process: the commands are listed in the order their
modules register them, which an earlier import of one of them would change.
tests/docs/test_command_line_docs.py checks that the page is up to date.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "command-line.md"
WIDTH = 100

INTRO = """# Command line

`calbench` is installed into `.venv/bin/` by `make test` or `make demo` (or by
`pip install -e .`). This page is generated from the commands' own `--help` texts by
`.venv/bin/python scripts/command_line_docs.py`; a test checks that it matches.

Conventions of every command:

- Exit status 0 on success; 2 for bad input, with one line on standard error (`error: ...`).
- Results go to the file given by `--out`; a short summary goes to standard output; progress
  bars go to standard error when it is a terminal.
- Lengths are in metres, angles in radians. The files are described in [formats.md](formats.md).
- `calbench --version` prints `calbench X.Y.Z`.

Boards (`--board`, the same options on every command that takes a board):

- `chessboard`: `--cols` and `--rows` count inner corners; `--square` is the square side (m).
- `charuco`: `--cols` and `--rows` count squares, as OpenCV's `CharucoBoard` does; `--square`
  and `--marker` (m); `--dictionary` an OpenCV name such as `DICT_6X6_250`.
- `circles` and `acircles`: symmetric and asymmetric circle grids; `--cols` and `--rows` count
  circles; `--square` is the centre spacing (m).
- `dotgrid`: the kiwifruit grid of dots (17 along x, 13 along y, 50 mm apart:
  `--cols 17 --rows 13 --square 0.05`). `--dot-radius` (m) corrects the dots' centroids for
  perspective and lens distortion.

`calbench target print` writes any of these boards at true scale, to print.

`calbench serve` runs the workbench (API, pages, 3D view); `calbench demo` serves four
simulated modules with demo users. The generator adds every new command to this page.
"""


def commands() -> Iterator[list[str]]:
    """The argument paths of every visible group and command, depth first, in their order."""
    from typer.main import get_command

    import calbench.cli as cli

    cli._register_commands()
    root = get_command(cli.app)

    def walk(cmd: object, path: list[str]) -> Iterator[list[str]]:
        yield path
        for name, sub in getattr(cmd, "commands", {}).items():
            if not getattr(sub, "hidden", False):
                yield from walk(sub, [*path, name])

    yield from walk(root, [])


def help_text(path: list[str]) -> str:
    """What `calbench PATH --help` prints on a 100-column terminal without colour."""
    import typer.rich_utils as rich_utils

    import calbench.cli as cli

    saved = (rich_utils.MAX_WIDTH, rich_utils.FORCE_TERMINAL, rich_utils.COLOR_SYSTEM)
    rich_utils.MAX_WIDTH, rich_utils.FORCE_TERMINAL, rich_utils.COLOR_SYSTEM = WIDTH, False, None
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
            cli.main([*path, "--help"])
    finally:
        rich_utils.MAX_WIDTH, rich_utils.FORCE_TERMINAL, rich_utils.COLOR_SYSTEM = saved
    lines = [line.rstrip() for line in out.getvalue().splitlines()]
    while lines and not lines[0]:
        lines.pop(0)
    while lines and not lines[-1]:
        lines.pop()
    return "\n".join(lines)


def render() -> str:
    """The whole page."""
    parts = [INTRO]
    for path in commands():
        title = " ".join(["calbench", *path])
        parts.append(f"## `{title}`\n\n```\n$ {title} --help\n{help_text(path)}\n```\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if "--list" in args:
        for path in commands():
            print(" ".join(["calbench", *path]))
        return 0
    text = render()
    if "--check" in args:
        if not PAGE.exists() or PAGE.read_text(encoding="utf-8") != text:
            print(f"{PAGE} is out of date: run scripts/command_line_docs.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text, encoding="utf-8")
    print(PAGE)
    return 0


if __name__ == "__main__":
    sys.exit(main())
