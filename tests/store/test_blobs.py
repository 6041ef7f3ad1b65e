"""The blob store: round trip, deduplication, and hashes that are not sha256 refused."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from calbench.errors import InvalidInputError, StorageError
from calbench.store import BlobStore


def test_round_trip_and_dedup(tmp_path: Path) -> None:
    blobs = BlobStore(tmp_path / "blobs")
    data = b"\x89PNG fake image bytes"
    sha = blobs.put(data)
    assert sha == hashlib.sha256(data).hexdigest()
    assert blobs.exists(sha) and blobs.get(sha) == data
    assert blobs.path(sha) == tmp_path / "blobs" / sha[:2] / sha
    assert blobs.put(data) == sha
    assert [p.name for p in (tmp_path / "blobs" / sha[:2]).iterdir()] == [sha]


@pytest.mark.parametrize(
    "bad",
    ["../../etc/passwd", "A" * 64, "a" * 63, "a" * 65, "/" + "a" * 63, "", 12, "a" * 63 + "\n"],
)
def test_bad_hash_refused(tmp_path: Path, bad: object) -> None:
    blobs = BlobStore(tmp_path)
    for op in (blobs.get, blobs.exists, blobs.path):
        with pytest.raises(InvalidInputError, match="not a sha256"):
            op(bad)  # type: ignore[arg-type]


def test_missing_blob_is_a_storage_error(tmp_path: Path) -> None:
    with pytest.raises(StorageError, match="not in the blob store"):
        BlobStore(tmp_path).get("0" * 64)
