"""The comparison of the run's subject and reference in table.md: the ratio row and the
pair the Findings' sentences compare (evaluation/comparison.py chooses the pair; the
run's own pair is summary.json's `meta.compare`, absent for the default hftpc / qp-mpc).
"""

from __future__ import annotations

from collections.abc import Mapping

from hftpc_bench.evaluation.comparison import (
    DEFAULT,
    Comparison,
    comparison_of,
    sentence_pair,
)
from hftpc_bench.reporting import cpu_rows

REFERENCE_CELL = "1 (reference)"


def ratio_row_name(pair: Comparison = DEFAULT) -> str:
    """"Per-step time ratio <subject> / <reference> (solver steps)"."""
    return f"Per-step time ratio {pair.label} (solver steps)"


def ratio_row(ctrls: Mapping[str, Mapping], names: list[str], meta: Mapping
              ) -> tuple[str, list[str]] | None:
    """The subject's cell is its ratio to the reference, the reference's cell "1
    (reference)", the others empty; None when the pair did not both run."""
    pair = comparison_of(names, (meta or {}).get("compare"))
    if pair is None:
        return None
    ratio = cpu_rows.ratio_cell(ctrls, pair.subject, pair.reference)
    return ratio_row_name(pair), [ratio if n == pair.subject else (
        REFERENCE_CELL if n == pair.reference else "") for n in names]


def findings_pair(names: list[str], meta: Mapping) -> tuple[str, str] | None:
    """The two controllers the Findings compare: the run's pair, else the first two."""
    pair = sentence_pair(names, (meta or {}).get("compare"))
    return None if pair is None else pair.names
