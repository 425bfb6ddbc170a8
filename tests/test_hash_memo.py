"""Remembered file hashes: reused for an unchanged file, never for one whose bytes changed."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tasks.warehouse import fingerprint
from tasks.warehouse.fingerprint import HashMemo, fingerprint_file, fingerprint_paths, use_hash_memo


@pytest.fixture
def memo_file(tmp_path: Path) -> Iterator[Path]:
    path = tmp_path / "hashes.json"
    use_hash_memo(path)
    yield path
    use_hash_memo(None)


def _reads(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    seen: list[Path] = []
    real = fingerprint._sha256_file

    def counting(path: Path, chunk: int = 1 << 22) -> str:
        seen.append(path)
        return real(path, chunk)

    monkeypatch.setattr(fingerprint, "_sha256_file", counting)
    return seen


def test_unchanged_files_are_not_read_again(
    tmp_path: Path, memo_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    for i in range(3):
        (logs / f"log{i}.bag").write_bytes(os.urandom(1000 + i))
    reads = _reads(monkeypatch)
    first = fingerprint_paths([logs])
    assert len(reads) == 3 and memo_file.is_file()
    use_hash_memo(memo_file)  # a new process: the memo comes from the file
    assert fingerprint_paths([logs]) == first
    assert len(reads) == 3


def test_a_rewrite_that_keeps_size_and_mtime_is_hashed_again(
    tmp_path: Path, memo_file: Path
) -> None:
    f = tmp_path / "log.bag"
    f.write_bytes(b"a" * 4096)
    before = fingerprint_file(f)
    st = f.stat()
    f.write_bytes(b"b" * 4096)  # same size ...
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))  # ... and mtime put back: ctime moves
    after = fingerprint_file(f)
    assert before != after == hashlib.sha256(b"b" * 4096).hexdigest()


def test_a_corrupt_memo_file_is_ignored(tmp_path: Path) -> None:
    path = tmp_path / "hashes.json"
    path.write_text("{not json")
    memo = HashMemo(path)
    f = tmp_path / "x"
    f.write_bytes(b"x")
    assert memo.get(f) is None
    memo.put(f, "d" * 64)
    memo.save()
    assert HashMemo(path).get(f) == "d" * 64
