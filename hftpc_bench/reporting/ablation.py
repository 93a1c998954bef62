"""The ablation view: controller variants that differ only in `fault_accommodation`.

Two controllers of a run form an ablation pair when they have the same base controller and
the same other settings (summary.json `meta.designs`, controllers/registry.py) and one is
handed the observer's fault estimate, the other not. With a pair on each of two bases (the
bases of the run's subject and reference: hftpc and qp-mpc by default) the Findings split
the gap of the dissertation's comparison — hftpc with the estimate against qp-mpc without
it — into the part of the estimator and the part of the controller, in IAE. Pure
functions of (summary, meta), as table.py.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from hftpc_bench.evaluation.comparison import DEFAULT, as_comparison
from hftpc_bench.reporting.cells import DASH, as_float, general, value_at

ESTIMATE, NONE = "estimate", "none"


@dataclass(frozen=True)
class AblationPair:
    """`with_estimate` and `without` run base `base` with the same other settings."""

    base: str
    with_estimate: str
    without: str


def ablation_pairs(meta: Mapping, names: list[str]) -> list[AblationPair]:
    """The pairs among the run's controllers `names`, in run order (the first controller of
    each accommodation per (base, settings) group)."""
    designs = meta.get("designs") or {}
    if not isinstance(designs, Mapping):
        return []
    groups: dict[tuple[str, str], dict[str, str]] = {}
    for name in names:
        d = designs.get(name)
        if not isinstance(d, Mapping):
            continue
        key = (str(d.get("base")), str(d.get("settings")))
        groups.setdefault(key, {}).setdefault(str(d.get("fault_accommodation")), name)
    return [AblationPair(base, g[ESTIMATE], g[NONE]) for (base, _), g in groups.items()
            if ESTIMATE in g and NONE in g]


def _iae(ctrls: Mapping[str, Mapping], name: str) -> float:
    return as_float(value_at(ctrls.get(name) or {}, "metrics", "iae"))


def ablation_section(ctrls: Mapping[str, Mapping], meta: Mapping, names: list[str]) -> list[str]:
    """table.md's "Ablation: fault accommodation" section (no lines without a pair)."""
    pairs = ablation_pairs(meta, names)
    if not pairs:
        return []
    lines = ["## Ablation: fault accommodation", "",
             "Variants of one controller that differ only in `fault_accommodation` (same "
             "base, same other settings, same plant, faults, noise and seed; each with its "
             "own observer and detector of the same design). `none`: the controller is "
             "handed f̂ = 0 and no detection; its observer still runs (docs/methods.md).", "",
             "| Controller | with the estimate | IAE | without it | IAE | without / with |",
             "|---|---|:---:|---|:---:|:---:|"]
    for p in pairs:
        a, b = _iae(ctrls, p.with_estimate), _iae(ctrls, p.without)
        ratio = f"{b / a:.3g}" if math.isfinite(a) and math.isfinite(b) and a > 0 else DASH
        lines.append(f"| {p.base} | {p.with_estimate} | {general(a)} | {p.without} | "
                     f"{general(b)} | {ratio} |")
    lines.append("")
    return lines


def _ordered(pairs: list[AblationPair], meta: Mapping
             ) -> tuple[AblationPair, AblationPair] | None:
    """The two pairs the attribution compares: those on the bases of the run's subject and
    reference (meta `compare`, else hftpc and qp-mpc; evaluation/comparison.py), else the
    first two."""
    by_base = {p.base: p for p in pairs}
    named = as_comparison(meta.get("compare")) or DEFAULT
    designs = meta.get("designs") if isinstance(meta.get("designs"), Mapping) else {}
    bases = [str((designs.get(n) or {}).get("base", n)) for n in named.names]
    if bases[0] != bases[1] and all(b in by_base for b in bases):
        return by_base[bases[0]], by_base[bases[1]]
    return (pairs[0], pairs[1]) if len(pairs) >= 2 else None


def _share(part: float, gap: float) -> str:
    return f"{general(part)} ({part / gap:.0%})"


def ablation_findings(ctrls: Mapping[str, Mapping], meta: Mapping, names: list[str]) -> list[str]:
    """The Findings' sentences of the ablation: per pair the estimate's effect, and with two
    pairs where the gap between them comes from (estimator vs controller), in IAE."""
    pairs = ablation_pairs(meta, names)
    out = []
    for p in pairs:
        a, b = _iae(ctrls, p.with_estimate), _iae(ctrls, p.without)
        if not (math.isfinite(a) and math.isfinite(b)):
            out.append(f"Fault estimate on {p.base}: IAE {general(a)} with it "
                       f"({p.with_estimate}), {general(b)} without ({p.without}); one of the "
                       "two is missing, so its effect is not measured.")
            continue
        if a == b:
            effect = "the same"
        elif a < b:
            effect = f"{b / a:.3g} times lower with it" if a > 0 else "lower with it"
        else:
            effect = f"{a / b:.3g} times higher with it" if b > 0 else "higher with it"
        out.append(f"Fault estimate on {p.base}: IAE {general(a)} with it ({p.with_estimate}) "
                   f"against {general(b)} without it ({p.without}): {effect}.")
    two = _ordered(pairs, meta)
    if two is None:
        return out
    A, B = two
    a_w, a_n = _iae(ctrls, A.with_estimate), _iae(ctrls, A.without)
    b_w, b_n = _iae(ctrls, B.with_estimate), _iae(ctrls, B.without)
    if not all(math.isfinite(v) for v in (a_w, a_n, b_w, b_n)):
        return out
    out.append(f"{A.base} vs {B.base}, both with the estimate: IAE {general(a_w)} vs "
               f"{general(b_w)}; both without it: {general(a_n)} vs {general(b_n)}.")
    gap = b_n - a_w
    head = (f"{A.with_estimate} with the estimate against {B.without} without it (the "
            f"dissertation's comparison): IAE {general(a_w)} vs {general(b_n)}")
    if abs(gap) <= 1e-12 * max(abs(a_w), abs(b_n), 1e-300):
        out.append(head + "; there is no gap to attribute.")
        return out
    out.append(
        head + f", a gap of {general(gap)}. The estimate accounts for "
        f"{_share(b_n - b_w, gap)} of it measured on {B.base} ({B.without} → "
        f"{B.with_estimate}) and {_share(a_n - a_w, gap)} measured on {A.base} "
        f"({A.without} → {A.with_estimate}); the controller ({A.base} vs {B.base}) for the "
        f"rest: {_share(b_w - a_w, gap)} with the estimate, {_share(b_n - a_n, gap)} "
        "without it.")
    return out
