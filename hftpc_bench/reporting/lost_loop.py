"""The Findings' sentences that name a lost loop: which controller left the error band for
good, from when, and with how many failed and uncertified steps (summary.json's
`metrics.band_lost`, evaluation/band_exit.py). Pure functions of the summary."""

from __future__ import annotations

from collections.abc import Mapping

from hftpc_bench.evaluation.band_exit import LOST_MIN_FRACTION
from hftpc_bench.reporting.cells import count, fixed, general, value_at


def lost_loop_sentences(ctrls: Mapping[str, Mapping], names: list[str], unit: str) -> list[str]:
    """One sentence per controller that lost the loop, then one naming those that did not
    (only when some did)."""
    out, held = [], []
    for n in names:
        c = ctrls.get(n) or {}
        lost = value_at(c, "metrics", "band_lost")
        if not isinstance(lost, Mapping) or not lost:
            if value_at(c, "metrics", "iae") is not None:
                held.append(n)
            continue
        eps = general(value_at(c, "metrics", "band"))
        when = (f"left the band ε = {eps} {unit} for good at t = {fixed(lost.get('t_s'))} s"
                if lost.get("entered") else f"never entered the band ε = {eps} {unit}")
        out.append(
            f"Lost loop: {n} {when}: |e| > ε at every step from then to the end of the run "
            f"({fixed(lost.get('duration_s'))} s, {count(lost.get('steps'))} steps), peak |e| "
            f"{general(lost.get('peak_abs_error'))} {unit}; {count(lost.get('failed_steps'))} "
            f"failed and {count(lost.get('uncertified_steps'))} uncertified steps in that "
            f"stretch ({count(c.get('failed_steps'))} failed, "
            f"{count(c.get('uncertified_steps'))} uncertified of its "
            f"{count(c.get('steps_run'))} steps).")
    if out and held:
        who = "it does not" if len(held) == 1 else "none of them does"
        out.append(f"Held the loop: {', '.join(held)} ({who} end the run outside the band "
                   f"for {LOST_MIN_FRACTION:.0%} of it or longer).")
    return out
