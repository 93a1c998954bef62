"""The comparison table as report.html shows it: the best cell per row marked, the rows
that carry no information folded under the table, the dissertation's figures beside the
cells they compare with (only where the dissertation has one).

table.md stays the plain, complete table (every row, the dissertation's two columns); this
is its reading view, from the same rows (table.table_rows) and numbers (row_values).
"""

from __future__ import annotations

from collections.abc import Mapping

from markupsafe import Markup, escape

from hftpc_bench.evaluation.comparison import DEFAULT_REFERENCE, DEFAULT_SUBJECT
from hftpc_bench.reporting import row_values as RV
from hftpc_bench.reporting.table import (
    ALL_STEPS_ROW,
    DISSERTATION_COLUMNS,
    TABLE_ROWS,
    TIMING_ROWS,
    row_label,
    summary_controllers,
    table_rows,
)

#: the dissertation's column -> the controller of this suite it compares with: its figures
#: are of HFTPC and QP-MPC, whichever pair the run compares (evaluation/comparison.py)
_DISSERTATION_CONTROLLER = {"MPC approach": DEFAULT_REFERENCE, "HFTPC": DEFAULT_SUBJECT}


def _dissertation(meta: Mapping, canonical: str, label: str) -> dict[str, str]:
    diss = meta.get("dissertation_table")
    if not isinstance(diss, Mapping):
        return {}
    ref = diss.get(canonical) or diss.get(label) or {}
    if not isinstance(ref, Mapping):
        return {}
    return {key: str(ref[key]) for key, _ in DISSERTATION_COLUMNS if ref.get(key) not in (None, "")}


def report_table(summary: Mapping, meta: Mapping) -> dict:
    """{"html": the table, "folded": [(row label, why)], "has_dissertation": bool}."""
    meta = meta or {}
    ctrls = summary_controllers(summary)
    names = list(ctrls)
    rows = table_rows(summary, meta)
    texts_of = dict(rows)
    diss_in_cell = all(c in names for c in _DISSERTATION_CONTROLLER.values())
    any_diss = any(_dissertation(meta, c, row_label(c, meta)) for c, _ in rows)
    head = "".join(f"<th>{escape(n)}</th>" for n in names)
    body: list[str] = []
    folded: list[tuple[str, str]] = []
    for canonical, cells in rows:
        label = row_label(canonical, meta)
        numbers = RV.row_numbers(canonical, ctrls)
        why = RV.no_information(cells, numbers)
        if canonical == ALL_STEPS_ROW and cells == texts_of.get(TIMING_ROWS[2]):
            why = f"the same as “{row_label(TIMING_ROWS[2], meta)}” (every timed step "
            why += "called a solver)"
        if why and canonical not in TABLE_ROWS:  # Table 4.4's own rows always show
            folded.append((label, why))
            continue
        texts = dict(zip(names, cells, strict=True))
        winners = RV.best(canonical, numbers, texts)
        diss = _dissertation(meta, canonical, label)
        tds = []
        for n, text in texts.items():
            cls = ' class="best"' if n in winners else ""
            extra = ""
            if diss_in_cell:
                col = next((k for k, c in _DISSERTATION_CONTROLLER.items() if c == n), None)
                if col in diss:
                    extra = f'<br><span class="diss">dissertation: {escape(diss[col])}</span>'
            tds.append(f"<td{cls}>{escape(text)}{Markup(extra)}</td>")
        if any_diss and not diss_in_cell:
            tds.append("<td class=\"diss\">" + escape(" / ".join(
                f"{k}: {v}" for k, v in diss.items())) + "</td>")
        how = RV.direction(canonical)
        title = f' title="{escape(RV.DIRECTION_TEXT[how])}"' if how else ""
        body.append(f"<tr><th scope=\"row\"{title}>{escape(label)}</th>{''.join(tds)}</tr>")
    if any_diss and not diss_in_cell:
        head += "<th>Dissertation ¹</th>"
    html = (f'<table class="comparison"><thead><tr><th>Comparison results</th>{head}</tr>'
            f"</thead><tbody>{''.join(body)}</tbody></table>")
    return {"html": Markup(html), "folded": folded, "has_dissertation": any_diss}
