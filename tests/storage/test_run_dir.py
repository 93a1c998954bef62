"""Run-directory files: written atomically, with the mode a plain open() would give them."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pandas as pd
import pytest

from hftpc_bench.storage.run_dir import write_atomic, write_json, write_parquet


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_write_atomic(tmp_path: Path) -> None:
    p = write_atomic(tmp_path / "sub" / "a.txt", "héllo")
    assert p.read_bytes() == "héllo".encode()
    write_atomic(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.txt"]


def test_atomic_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        a = write_atomic(tmp_path / "a.txt", "x")
        j = write_json(tmp_path / "b.json", {"a": 1})
        q = write_parquet(tmp_path / "c.parquet", pd.DataFrame({"a": [1]}))
        assert [_mode(p) for p in (a, j, q)] == [0o644] * 3
        os.umask(0o077)
        assert _mode(write_atomic(tmp_path / "d.txt", "x")) == 0o600
    finally:
        os.umask(old)


def test_a_parquet_write_that_fails_leaves_the_old_file_and_no_temp(tmp_path: Path) -> None:
    p = write_parquet(tmp_path / "steps.parquet", pd.DataFrame({"a": [1.0, 2.0]}))
    before = p.read_bytes()
    bad = pd.DataFrame({"a": [object(), object()]})  # pyarrow cannot convert it
    with pytest.raises(Exception, match="object"):
        write_parquet(p, bad)
    assert p.read_bytes() == before
    assert [x.name for x in tmp_path.iterdir()] == ["steps.parquet"]
    assert pd.read_parquet(p)["a"].tolist() == [1.0, 2.0]


def test_a_writer_failing_with_oserror_names_the_file(tmp_path: Path) -> None:
    def full_disk(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="cannot write the file") as exc:
        write_atomic(tmp_path / "x.parquet", full_disk)
    assert exc.value.filename == str(tmp_path / "x.parquet")
    assert list(tmp_path.iterdir()) == []
