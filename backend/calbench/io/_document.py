"""Reading and writing the JSON documents of calbench/<kind>@<version> (shared/FORMATS.md).

What every format reader shares: the document must be a JSON object whose "format" is the one
this version reads; numeric entries are checked for shape and finiteness; a file that cannot
be read or parsed, or whose document is refused, gives an InvalidInputError naming the file.
`kind` ("camera", "stereo") names the document in the messages.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from calbench.errors import InvalidInputError

T = TypeVar("T")


def check_format(d: Any, expected: str, kind: str, source: str | None = None) -> None:
    """InvalidInputError unless d is a mapping whose "format" is `expected`.

    Another version of the same format ("calbench/robot@2") and another document altogether
    get different messages, prefixed by `source` (a file name) when given.
    """
    where = f"{source}: " if source else ""
    if not isinstance(d, Mapping):
        raise InvalidInputError(f"{where}a {expected} document must be a JSON object")
    fmt = d.get("format")
    if fmt == expected:
        return
    family = expected.split("@")[0] + "@"
    if isinstance(fmt, str) and fmt.startswith(family):
        raise InvalidInputError(
            f"{where}unsupported {kind} format version {fmt!r}; "
            f"this version of calbench reads {expected!r}"
        )
    raise InvalidInputError(f"{where}not a {expected} document (format is {fmt!r})")


def numeric_array(
    d: Mapping[str, Any], key: str, shape: tuple[int, ...], kind: str
) -> np.ndarray:
    """d[key] as a finite float64 array of `shape` (any shape for ()); InvalidInputError
    naming the key when it is missing, not numeric, of another shape or not finite."""
    try:
        arr = np.asarray(d[key], dtype=np.float64)
    except KeyError as exc:
        raise InvalidInputError(f"{kind} document has no {key!r}") from exc
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{kind} document: {key!r} is not numeric") from exc
    if shape and arr.shape != shape:
        raise InvalidInputError(
            f"{kind} document: {key!r} must have shape {shape}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{kind} document: {key!r} contains NaN or infinite values")
    return arr


def write_document(path: str | Path, doc: Mapping[str, Any]) -> None:
    """Write a document as indented JSON."""
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


def read_document(path: str | Path, kind: str, from_dict: Callable[[Any], T]) -> T:
    """from_dict of the JSON document in the file; InvalidInputError naming the file when it
    cannot be read, is not JSON, or from_dict refuses it."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except OSError as exc:
        raise InvalidInputError(f"cannot read {kind} file {p}: {exc.strerror}") from exc
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{kind} file {p} is not valid JSON: {exc}") from exc
    try:
        return from_dict(doc)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{p}: {exc}") from exc
