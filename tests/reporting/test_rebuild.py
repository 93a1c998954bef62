"""rebuild: the same table.md, figures and page from what the run directory stores."""

from __future__ import annotations

from pathlib import Path

import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.reporting import plots
from hftpc_bench.reporting.rebuild import rebuild

from .synthetic_run import synthetic_run_dir


@pytest.mark.slow
def test_rebuild_reproduces_the_table(tmp_path: Path) -> None:
    d, df, summary = synthetic_run_dir(tmp_path)
    original = (d / "table.md").read_bytes()
    df.to_parquet(d / "steps.parquet")
    out = rebuild(d)
    assert (d / "table.md").read_bytes() == original
    assert [p.name for p in out["figures"]] == list(plots.FIGURES)
    assert all(p.stat().st_size > 1000 for p in out["figures"])
    assert out["report"].read_text(encoding="utf-8").count("data:image/png;base64,") == len(
        plots.FIGURES)
    out2 = rebuild(d, plots=False)
    assert out2["figures"] == [] and (d / "table.md").read_bytes() == original


def test_rebuild_without_steps_or_summary_says_so(tmp_path: Path) -> None:
    d, _, _ = synthetic_run_dir(tmp_path)
    with pytest.raises(InputError, match="steps.parquet"):
        rebuild(d)
    with pytest.raises(InputError, match="not found"):
        rebuild(tmp_path / "nope")
