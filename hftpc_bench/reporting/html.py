"""report.html: one self-contained page per run, and the shared page machinery.

The pages come from the jinja2 templates in hftpc_bench/templates (autoescaped), with the
one style sheet inlined, so a page opens anywhere without a server or a network.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.reporting.cells import DASH, count, value_at
from hftpc_bench.reporting.table import summary_controllers
from hftpc_bench.storage.run_dir import read_run_json, write_atomic

#: the files of a run directory the page links to (relative links, beside report.html)
DATA_FILES = ("steps.parquet", "summary.json", "table.md", "manifest.json")
_FIGURE_ORDER = ("outputs", "inputs", "errors", "mode", "faults", "timing")


def _templates():
    """The jinja2 environment of hftpc_bench/templates (autoescaped: every value is text)."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    return Environment(loader=FileSystemLoader(Path(__file__).resolve().parents[1] / "templates"),
                       autoescape=select_autoescape(("html",)), keep_trailing_newline=True)


def page_css() -> str:
    """The one style sheet of the run report and the index page."""
    css = Path(__file__).resolve().parents[1] / "templates" / "style.css"
    return css.read_text(encoding="utf-8")


def render_page(template: str, **context: Any) -> str:
    """A page from hftpc_bench/templates/<template>, with the shared style."""
    return _templates().get_template(template).render(css=page_css(), **context)


def markdown_to_html(md: str) -> str:
    """CommonMark with pipe tables (markdown-it-py); raw HTML in the text is escaped."""
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False}).enable("table").render(md)


def _table_section(table_md: str) -> str:
    """table.md as HTML without its own title (the page has one h1)."""
    lines = table_md.splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return markdown_to_html("\n".join(lines))


def _status_rows(summary: Mapping) -> list[dict]:
    rows = []
    for name, c in summary_controllers(summary).items():
        counts = c.get("status_counts") or {}
        text = ", ".join(f"{k}: {count(v)}" for k, v in counts.items()) if counts else DASH
        rows.append({"name": name, "status": str(c.get("status", DASH)),
                     "steps": f"{count(c.get('steps_run'))} / {count(c.get('steps_total'))}",
                     "counts": text, "message": str(c.get("message") or "")})
    return rows


def render_html(run_dir: Path | str) -> Path:
    """Write ``report.html``: one self-contained page (inline CSS, PNGs as data URIs) from
    templates/report.html, linking to the run's data files beside it.

    Reads manifest.json, summary.json, table.md and figures/*.png; a missing manifest, table
    or figure is stated on the page rather than failing the report.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("run directory not found", file=str(run_dir))
    summary = read_run_json(run_dir / "summary.json", required=True)
    if not isinstance(summary, Mapping):
        raise InputError("summary.json must hold a JSON object", file=str(run_dir / "summary.json"))
    manifest = read_run_json(run_dir / "manifest.json", required=False)
    table_path = run_dir / "table.md"
    table_md = table_path.read_text(encoding="utf-8") if table_path.exists() else None

    title = str(summary.get("scenario") or value_at(summary, "meta", "scenario") or run_dir.name)
    pngs = sorted((run_dir / "figures").glob("*.png")) if (run_dir / "figures").is_dir() else []
    pngs.sort(key=lambda p: (_FIGURE_ORDER.index(p.stem) if p.stem in _FIGURE_ORDER
                             else len(_FIGURE_ORDER), p.name))
    figures = [{"stem": p.stem, "name": p.name,
                "b64": base64.b64encode(p.read_bytes()).decode("ascii")} for p in pngs]
    page = render_page(
        "report.html", title=f"hftpc-bench report: {title}", scenario=title,
        seed=summary.get("seed"), status=summary.get("status", DASH),
        started=(manifest or {}).get("started") if isinstance(manifest, Mapping) else None,
        data_files=[{"name": f, "href": f, "present": (run_dir / f).exists()}
                    for f in DATA_FILES],
        table_html=_table_section(table_md) if table_md is not None else None,
        controllers=_status_rows(summary), figures=figures,
        manifest_json=(json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=False)
                       if manifest is not None else None))
    return write_atomic(run_dir / "report.html", page)
