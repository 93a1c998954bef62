"""Writing a run's reports, and `rebuild`: the same code path from what the directory stores.

A fresh run and `hftpc-bench report <run>` both go through write_report, so both write the
same table.md, figures and report.html from summary.json (with its ``meta``) and
steps.parquet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.reporting.cells import as_float, value_at
from hftpc_bench.reporting.html import render_html
from hftpc_bench.reporting.table import summary_controllers, table_markdown
from hftpc_bench.storage.run_dir import read_run_json, write_atomic


def _plot_meta(summary: Mapping, meta: Mapping) -> dict:
    """meta for the figures: controller order and the band from the summary, if not given."""
    pm = dict(meta)
    ctrls = summary_controllers(summary)
    pm.setdefault("controllers", list(ctrls))
    if "band" not in pm:
        bands = [as_float(value_at(c, "metrics", "band")) for c in ctrls.values()]
        bands = [b for b in bands if math.isfinite(b)]
        if bands:
            pm["band"] = max(bands)
    pm.setdefault("scenario", summary.get("scenario"))
    return pm


def write_report(
    run_dir: Path | str, summary: Mapping, df: Any = None, *, plots: bool = True
) -> dict[str, Any]:
    """Write table.md, figures/ (when `plots` and a steps DataFrame are given) and report.html.

    The one code path for a fresh run and for `rebuild`, so both write the same table.
    The meta used is ``summary["meta"]``.
    """
    run_dir = Path(run_dir)
    meta = summary.get("meta") or {}
    from hftpc_bench.storage.run_dir import refuse_symlink

    for name in ("figures", "table.md", "report.html"):  # before anything is written
        refuse_symlink(run_dir / name)
    table_path = write_atomic(run_dir / "table.md", table_markdown(summary, meta))
    figures: list[Path] = []
    if plots and df is not None:
        from hftpc_bench.reporting.plots import make_all

        figures = make_all(df, _plot_meta(summary, meta), run_dir / "figures")
    from hftpc_bench.storage.ownership import record_files

    record_files(run_dir, "run", [f"figures/{p.name}" for p in figures], create=False)
    report = render_html(run_dir)
    return {"table": table_path, "figures": figures, "report": report}


def rebuild(run_dir: Path | str, *, plots: bool = True) -> dict[str, Any]:
    """Regenerate table.md, figures and report.html from what the run directory stores."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("run directory not found", file=str(run_dir))
    from hftpc_bench.storage.run_dir import writer_state

    state, pid = writer_state(run_dir)
    if state == "running":
        raise InputError(f"the run is still being written (pid {pid}); wait for it",
                         file=str(run_dir))
    if state == "crashed" and not (run_dir / "summary.json").exists():
        from hftpc_bench.errors import RunFailedError

        raise RunFailedError(f"{run_dir}: the run did not complete: its writer (pid {pid}) "
                             "stopped without finishing (killed or crashed); the steps "
                             "computed up to the last flush are in steps.partial/")
    summary = read_run_json(run_dir / "summary.json", required=True)
    if not isinstance(summary, Mapping):
        raise InputError("summary.json must hold a JSON object", file=str(run_dir / "summary.json"))
    df = None
    if plots:
        steps = run_dir / "steps.parquet"
        if not steps.exists():
            raise InputError(
                "steps.parquet not found, so the figures cannot be redrawn (rebuild without "
                "plots to regenerate only the table and the page)",
                file=str(run_dir),
            )
        from hftpc_bench.storage.run_dir import read_parquet

        df = read_parquet(steps)
    return write_report(run_dir, summary, df, plots=plots)
