"""The comparison table's metric rows and metric definitions, generated from the metric
catalog (evaluation/metric_catalog.py): a row is picked by its metric's key, its text, cells
and definition come from the record, and a key that is not in the catalog raises.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

from hftpc_bench.evaluation.metric_catalog import Metric, metric, metrics, ordered
from hftpc_bench.reporting.cells import fixed, general, interval, value_at

__all__ = ["definition_lines", "metric_cell", "metric_row", "other_metric_rows"]

Row = tuple[str, list[str]]

_FORMATS: dict[str, Callable[..., str]] = {"general": general, "fixed": fixed,
                                           "interval": interval}


def metric_cell(m: Metric, c: Mapping) -> str:
    """One controller's cell of a metric's row, in the record's format."""
    fmt = _FORMATS.get(m.fmt)
    if fmt is None:
        raise ValueError(f"metric {m.key!r} has no standard cell (format {m.fmt!r}): the "
                         "table must give its row's cell function")
    return fmt(value_at(c, "metrics", m.key))


def metric_row(key: str, ctrls: Mapping[str, Mapping], names: Sequence[str],
               cell: Callable[[Mapping], str] | None = None) -> Row:
    """(row text, one cell per controller) of the metric `key`; `cell` for a row whose
    cells are more than the value in its format (UnknownMetricError for an unknown key)."""
    m = metric(key)
    if not m.row:
        raise ValueError(f"metric {key!r} has no row of its own (row=False in the catalog)")
    fn = cell or (lambda c: metric_cell(m, c))
    return m.title, [fn(ctrls[n]) for n in names]


def other_metric_rows(ctrls: Mapping[str, Mapping], names: Sequence[str],
                      placed: Iterable[str]) -> list[Row]:
    """The rows of every metric with a row that is not in `placed` (the keys the table put
    elsewhere), in REPORT_ORDER then catalog order."""
    return [metric_row(m.key, ctrls, names) for m in ordered(
        [m for m in metrics() if m.row], placed)]


def definition_lines(layout: Sequence[str], concepts: Mapping[str, str]) -> list[str]:
    """The definitions under the table: each key of `layout` (a concept of `concepts`, else a
    metric key), then every other metric whose definition the table prints."""
    lines = []
    for key in layout:
        text = concepts[key] if key in concepts else metric(key).definition
        if not text:
            raise ValueError(f"metric {key!r} has no definition to print")
        lines.append(f"- **{key}**: {text}")
    rest = ordered([m for m in metrics() if m.definition and m.define_in_table], _metric_keys(
        layout, concepts))
    return lines + [f"- **{m.key}**: {m.definition}" for m in rest]


def _metric_keys(layout: Sequence[str], concepts: Mapping[str, str]) -> list[str]:
    """The metric keys among a definitions layout's keys."""
    return [k for k in layout if k not in concepts]
