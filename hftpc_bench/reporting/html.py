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
from hftpc_bench.reporting.report_table import report_table
from hftpc_bench.reporting.table import summary_controllers
from hftpc_bench.storage.run_dir import read_run_json, write_atomic

#: the files of a run directory the page links to (relative links, beside report.html)
DATA_FILES = ("steps.parquet", "summary.json", "table.md", "manifest.json")
_FIGURE_ORDER = ("outputs", "errors", "inputs", "states", "faults", "detection", "mode",
                 "certificate", "timing")
#: the figures shown right after the Findings (the answer); the rest follow the table
KEY_FIGURES = ("outputs", "errors")
#: what each figure shows (the caption under it on the page)
CAPTIONS = {
    "outputs": "Tracked output of each controller against the reference (dashed black), with "
               "zoomed windows after each fault onset and set-point step below.",
    "errors": "Tracking error e = y − r per controller: the whole run (symmetric log scale "
              "beyond the band) and the band ±ε that defines convergence.",
    "inputs": "Control inputs per channel and controller; the input bounds are marked at "
              "the edge when they lie far outside the signal.",
    "states": "Every state of the plant (true) per controller, with the observer's estimate "
              "dashed.",
    "faults": "Each fault channel: the fault as injected (additive equivalent) against each "
              "controller's estimate, one panel per controller where the truth depends on "
              "the controller's own input.",
    "detection": "Fault detection: the norm of the fault estimate against the detector "
                 "threshold, the detector flag, and the observer's output residual.",
    "mode": "Which plant mode (or T–S rule weight) was active over time, per controller.",
    "certificate": "hftpc's certified cost bound γ(k) per step, and which steps were "
                   "certified, failed or reused a gain.",
    "timing": "Controller time per step against the sampling period, and its distribution "
              "over the solver steps.",
}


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


def _table_sections(table_md: str) -> dict[str, str]:
    """table.md split for the page: its notes (below the table), Findings, definitions, and
    any other section, each as HTML; the markdown table itself is left out (the page draws
    its own, report_table.py) and so is the title (the page has one h1)."""
    parts: dict[str, list[str]] = {"notes": []}
    key = "notes"
    for line in table_md.splitlines():
        if line.startswith("# "):
            continue
        if line.startswith("## "):
            title = line[3:].strip()
            key = {"Findings": "findings", "Metric definitions": "definitions"}.get(title, title)
            parts.setdefault(key, [])
            if key not in ("findings", "definitions"):
                parts[key].append(line)
            continue
        if key == "notes" and line.startswith("|"):
            continue
        parts[key].append(line)
    return {k: markdown_to_html("\n".join(v)) for k, v in parts.items()}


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
    figures = [{"stem": p.stem, "name": p.name, "caption": CAPTIONS.get(p.stem, p.stem),
                "b64": base64.b64encode(p.read_bytes()).decode("ascii")} for p in pngs]
    sections = _table_sections(table_md) if table_md is not None else {}
    meta = summary.get("meta") if isinstance(summary.get("meta"), Mapping) else {}
    table = report_table(summary, meta) if summary_controllers(summary) else None
    page = render_page(
        "report.html", title=f"hftpc-bench report: {title}", scenario=title,
        seed=summary.get("seed"), status=summary.get("status", DASH),
        started=(manifest or {}).get("started") if isinstance(manifest, Mapping) else None,
        data_files=[{"name": f, "href": f, "present": (run_dir / f).exists()}
                    for f in DATA_FILES],
        findings_html=sections.pop("findings", None),
        definitions_html=sections.pop("definitions", None),
        notes_html=sections.pop("notes", None), other_sections=list(sections.values()),
        table=table, table_missing=table_md is None,
        controllers=_status_rows(summary),
        key_figures=[f for f in figures if f["stem"] in KEY_FIGURES],
        figures=[f for f in figures if f["stem"] not in KEY_FIGURES],
        manifest_json=(json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=False)
                       if manifest is not None else None))
    return write_atomic(run_dir / "report.html", page)
