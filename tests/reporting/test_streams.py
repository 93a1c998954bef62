"""Issue 27: while --json runs, stdout (Python's and fd 1) goes to stderr."""

from __future__ import annotations

import os

from hftpc_bench.reporting.streams import stdout_to_stderr


def test_prints_and_fd1_writes_go_to_stderr(capfd):
    with stdout_to_stderr():
        print("from python")
        os.write(1, b"from fd 1\n")
    print("after")
    out, err = capfd.readouterr()
    assert out == "after\n"
    assert "from python" in err and "from fd 1" in err
