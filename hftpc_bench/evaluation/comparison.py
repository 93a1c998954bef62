"""Which two controllers a run compares: the subject and the reference.

The scenario names them (`controllers.compare: {subject: A, reference: B}`) or the command
line does (`--compare A,B`); without either, the pair is hftpc against qp-mpc when both ran,
as before the pair could be named. Every comparison of two controllers (the ratio row and
the Findings of table.md, summary.json's `ratios`, a sweep's step-time ratio, the ablation's
attribution) asks this module, so any registered controller or labelled variant can be
either side. Pure: names in, a pair out (docs/scenario-format.md).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

#: the pair compared when the run names none (the benchmark's question: hftpc vs qp-mpc)
DEFAULT_SUBJECT = "hftpc"
DEFAULT_REFERENCE = "qp-mpc"


@dataclass(frozen=True)
class Comparison:
    """subject / reference: a ratio is the subject's figure over the reference's."""

    subject: str
    reference: str

    @property
    def names(self) -> tuple[str, str]:
        return self.subject, self.reference

    @property
    def is_default(self) -> bool:
        return self.names == (DEFAULT_SUBJECT, DEFAULT_REFERENCE)

    @property
    def label(self) -> str:
        """"a / b", as rows and sentences print the ratio."""
        return f"{self.subject} / {self.reference}"

    def key(self, stem: str) -> str:
        """`stem` + "_<subject>_over_<reference>" with the names as identifiers: for the
        default pair exactly the keys written before the pair could be named
        (step_time_hftpc_over_qp_mpc, step_time_sgm_ratio_hftpc_over_qp_mpc)."""
        return f"{stem}_{ident(self.subject)}_over_{ident(self.reference)}"

    def to_list(self) -> list[str]:
        return [self.subject, self.reference]


DEFAULT = Comparison(DEFAULT_SUBJECT, DEFAULT_REFERENCE)


def ident(name: str) -> str:
    """A controller name as part of a key: every run of non-alphanumerics one "_"."""
    return re.sub(r"[^0-9A-Za-z]+", "_", name).strip("_")


def as_comparison(value: object) -> Comparison | None:
    """A Comparison from summary.json's meta `compare` ([subject, reference]) or a tuple;
    None for anything else (an older summary has none)."""
    if isinstance(value, Comparison):
        return value
    if (isinstance(value, (list, tuple)) and len(value) == 2
            and all(isinstance(v, str) for v in value)):
        return Comparison(value[0], value[1])
    return None


def comparison_of(names: Sequence[str], named: object = None) -> Comparison | None:
    """The pair the run's ratios compare: `named` (the scenario's or --compare) when both
    of its controllers ran, else hftpc / qp-mpc when both ran, else None (no ratio)."""
    ran = set(names)
    pair = as_comparison(named)
    if pair is not None and set(pair.names) <= ran:
        return pair
    return DEFAULT if set(DEFAULT.names) <= ran else None


def sentence_pair(names: Sequence[str], named: object = None) -> Comparison | None:
    """The pair the Findings' sentences compare: `comparison_of`, else the first two
    controllers of the run (None with fewer than two)."""
    pair = comparison_of(names, named)
    if pair is None and len(names) >= 2:
        return Comparison(names[0], names[1])
    return pair


def parse_compare(text: str) -> Comparison:
    """`--compare A,B` -> Comparison(A, B) (ValueError for another shape or A == B)."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"--compare takes two controller names, SUBJECT,REFERENCE (got "
                         f"{text!r})")
    if parts[0] == parts[1]:
        raise ValueError(f"--compare names '{parts[0]}' twice; a comparison needs two "
                         "controllers")
    return Comparison(parts[0], parts[1])
