"""Result files get the mode a plain open() would give them (readable per the umask)."""

from __future__ import annotations

import os
import stat

import pandas as pd

from hftpc_bench.storage.run_dir import write_atomic, write_json, write_parquet


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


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
