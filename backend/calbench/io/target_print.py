"""A printable board: vector SVG or PDF at true scale, with its parameters and a 100 mm scale bar.

`board_svg(board)` writes the board's shapes (`vision.board_layout`) as SVG in millimetres
(width="...mm", a viewBox in mm, so 1 user unit is 1 mm on paper), the squares and marker cells
as one path (no hairline seams between adjacent cells) and the dots as circles; below the board
a strip carries a 100 mm scale bar with 10 mm ticks and one line of text naming the board's
parameters (the `--board` options that read it), so a technician who prints it can check the
print's scale with a ruler and knows what to type. `write_target(path, board)` writes .svg
directly and .pdf through PyMuPDF's SVG conversion (vector, the page in points at 72/25.4 per mm).
"""

from __future__ import annotations

from pathlib import Path

from calbench.errors import InvalidInputError
from calbench.vision.board_layout import BoardLayout, board_layout
from calbench.vision.targets import Board, CharucoTarget, CircleGrid, DotGrid, board_name

SCALE_BAR_MM = 100.0
STRIP_MM = 22.0
"""Height of the strip below the board that holds the scale bar and the text, mm."""
FORMATS = (".svg", ".pdf")


def board_options(board: Board) -> str:
    """The command-line options that describe `board` (FORMATS.md), lengths in metres."""
    name = board_name(board)
    if isinstance(board, CharucoTarget):
        return (
            f"--board charuco --cols {board.cols} --rows {board.rows} --square "
            f"{board.square:g} --marker {board.marker:g} --dictionary {board.dictionary}"
        )
    if isinstance(board, CircleGrid):
        return (
            f"--board {name} --cols {board.cols} --rows {board.rows} --square "
            f"{board.spacing:g} --dot-radius {board.radius:.4g}"
        )
    if isinstance(board, DotGrid):
        return (
            f"--board dotgrid --cols {board.cols} --rows {board.rows} --square "
            f"{board.pitch:g} --dot-radius {board.dot_radius:g}"
        )
    return f"--board chessboard --cols {board.cols} --rows {board.rows} --square {board.square:g}"


def _path(layout: BoardLayout, ox: float, oy: float) -> str:
    parts = []
    for x0, y0, x1, y1 in layout.rects:
        x, y = (x0 - ox) * 1000.0, (y0 - oy) * 1000.0
        parts.append(
            f"M{x:.4f} {y:.4f}h{(x1 - x0) * 1000:.4f}v{(y1 - y0) * 1000:.4f}"
            f"h{-(x1 - x0) * 1000:.4f}z"
        )
    return "".join(parts)


def board_svg(board: Board) -> str:
    """The SVG document (text) of `board` at true scale (module docstring)."""
    layout = board_layout(board)
    ox, oy, _, _ = layout.paper
    bw, bh = (s * 1000.0 for s in layout.size)
    width = max(bw, SCALE_BAR_MM + 20.0)
    height = bh + STRIP_MM
    left = (width - bw) / 2.0
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.3f}mm" height="{height:.3f}mm" '
        f'viewBox="0 0 {width:.3f} {height:.3f}">',
        f'<rect x="0" y="0" width="{width:.3f}" height="{height:.3f}" fill="#ffffff"/>',
        f'<g transform="translate({left:.4f} 0)" fill="#000000">',
    ]
    if len(layout.rects):
        out.append(f'<path fill-rule="nonzero" d="{_path(layout, ox, oy)}"/>')
    for x, y, r in layout.circles:
        out.append(
            f'<circle cx="{(x - ox) * 1000:.4f}" cy="{(y - oy) * 1000:.4f}" r="{r * 1000:.4f}"/>'
        )
    out.append("</g>")
    bar_x, bar_y = (width - SCALE_BAR_MM) / 2.0, bh + 4.0
    out.append(
        f'<g fill="#000000"><rect x="{bar_x:.3f}" y="{bar_y:.3f}" '
        f'width="{SCALE_BAR_MM:.3f}" height="1.5"/>'
    )
    for k in range(11):
        tall = 4.0 if k % 5 == 0 else 2.5
        out.append(
            f'<rect x="{bar_x + 10.0 * k - 0.15:.3f}" y="{bar_y - tall + 1.5:.3f}" '
            f'width="0.3" height="{tall:.3f}"/>'
        )
    out.append("</g>")
    text_y = bar_y + 7.0
    out.append(
        f'<text x="{width / 2:.3f}" y="{text_y:.3f}" font-family="Helvetica, Arial, '
        'sans-serif" font-size="3" text-anchor="middle">'
        f"scale bar {SCALE_BAR_MM:.0f} mm: print at 100 % (no fit to page)</text>"
    )
    out.append(
        f'<text x="{width / 2:.3f}" y="{text_y + 4.5:.3f}" font-family="Helvetica, '
        'Arial, sans-serif" font-size="2.6" text-anchor="middle">'
        f"calbench {board_options(board)}</text>"
    )
    out.append("</svg>")
    return "\n".join(out) + "\n"


def page_size_mm(board: Board) -> tuple[float, float]:
    """(width, height) in mm of the page `board_svg` writes."""
    bw, bh = (s * 1000.0 for s in board_layout(board).size)
    return (max(bw, SCALE_BAR_MM + 20.0), bh + STRIP_MM)


def write_target(path: Path, board: Board) -> None:
    """Write `board` as .svg or .pdf (by the suffix) at true scale; InvalidInputError for
    another suffix."""
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise InvalidInputError(
            f"--out {path}: a target is written as .svg or .pdf, not {suffix or 'no suffix'!r}"
        )
    svg = board_svg(board)
    if suffix == ".svg":
        path.write_text(svg, encoding="utf-8")
        return
    import pymupdf

    with pymupdf.open(stream=svg.encode("utf-8"), filetype="svg") as doc:
        pdf = doc.convert_to_pdf()
    path.write_bytes(pdf)
