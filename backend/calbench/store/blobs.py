"""Content-addressed blobs (the encoded images of captures) under `<data_dir>/blobs/ab/abcd...`.

A blob's name is the sha256 of its bytes, so a job's inputs name images by hash and any result
can be recomputed bit for bit. Writes are atomic (a temporary file renamed into place) and
deduplicated. Every hash is checked to be 64 lowercase hex digits before it becomes a path, so
no request reaches the file system unchecked.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

from calbench.errors import InvalidInputError, StorageError

_SHA256 = re.compile(r"[0-9a-f]{64}")


def check_sha(sha: object) -> str:
    """`sha` itself when it is a sha256 in 64 lowercase hex digits; InvalidInputError if not."""
    if not isinstance(sha, str) or _SHA256.fullmatch(sha) is None:
        shown = repr(sha)[:80]
        raise InvalidInputError(f"blob hash {shown} is not a sha256 (64 lowercase hex digits)")
    return sha


class BlobStore:
    """Blobs by sha256 under `root` (created on the first write)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, sha: str) -> Path:
        """Where the blob `sha` lives (whether or not it exists); the hash is checked first."""
        sha = check_sha(sha)
        return self.root / sha[:2] / sha

    def exists(self, sha: str) -> bool:
        """Whether the blob `sha` is stored."""
        return self.path(sha).is_file()

    def put(self, data: bytes) -> str:
        """Store `data` and return its sha256; storing the same bytes twice writes once."""
        sha = hashlib.sha256(data).hexdigest()
        target = self.path(sha)
        if target.is_file():
            return sha
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            # rename is atomic: a reader sees the whole blob or none; a racing writer of the
            # same bytes replaces it with identical content
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return sha

    def get(self, sha: str) -> bytes:
        """The bytes of blob `sha`; StorageError when it is not stored."""
        path = self.path(sha)
        try:
            return path.read_bytes()
        except FileNotFoundError:
            raise StorageError(f"blob {sha} is not in the blob store at {self.root}") from None
