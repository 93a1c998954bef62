"""The timing gate around timing_gate.py's statistics: judging each pass's samples of every
(scenario, controller, signal) against the baseline's, and the report rows of the confirmed
verdicts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.studies.regress import timing_gate as tg
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS, PAIR, PAIR_LABEL

#: timing gate defaults
DEFAULT_TIMING_THRESHOLD = tg.DEFAULT_FLOOR  # the floor of every pair's threshold
DEFAULT_ALPHA = tg.DEFAULT_ALPHA
#: passes of the timing gate at most: the first, then fresh-process re-measurements of
#: flagged or busy pairs (a flag must be confirmed by the next judged pass)
DEFAULT_MAX_PASSES = 3
#: unchanged passes recorded by --update, whose spread sets each pair's threshold
DEFAULT_NOISE_PASSES = 5
#: a pass whose unpreempted samples (in at least one repeat) cover less than this share of a
#: pair's steps was starved by other processes: "busy", re-measured, not judged
DEFAULT_MIN_CPU_SHARE = 0.8


@dataclass
class TimingCheck:
    """One timing comparison: a signal of a controller (or the hftpc/qp-mpc step ratio),
    judged in up to `max_passes` passes; `verdict` is the confirmed (final) one."""

    scenario: str
    subject: str  # a controller name or "hftpc/qp-mpc"
    signal: str  # "step" (the whole controller step) or "solve" (the solver's own time)
    baseline: float | None  # normalized median
    current: float | None  # normalized median, first pass
    change: float | None  # relative change (median of per-step ratios), first pass
    p_value: float | None  # first pass
    verdict: str  # same | slower | faster | busy | unconfirmed | moved | n/a
    threshold: float | None = None  # the smallest change flagged (this pair's noise)
    passes: list[str] = field(default_factory=list)  # per-pass verdicts
    changes: list[float | None] = field(default_factory=list)  # per-pass changes
    note: str = ""


def base_signal(timing: Mapping, sig: str) -> dict | None:
    """A signal's baseline record; a version-1 baseline holds the step signal only, at the
    top of `timing` (no threshold of its own: the floor applies)."""
    if isinstance(timing.get(sig), dict):
        return timing[sig]
    if sig == "step" and "normalized_samples" in timing:
        return {"normalized_samples": timing["normalized_samples"], "threshold": None}
    return None


def _as_array(values: Sequence | None) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values or []], float)


def coverage(pass_pair: Mapping) -> dict[str, float]:
    """Per signal, the share of steps with a usable sample in one pass."""
    cov = pass_pair.get("coverage") or {}
    return {sig: float(cov.get(sig, pass_pair["cpu_share"])) for sig in tg.SIGNALS}


def judge_pass(base_sd: Mapping, pass_t: Mapping[tuple[str, str], dict], name: str,
               floor: float, alpha: float, min_share: float,
               judged: dict[tuple[str, str, str], list[tg.Judgement]]) -> None:
    """Judge every signal of `name`'s pairs measured in one pass; append to `judged`."""
    for ctrl in CONTROLLERS:
        if (name, ctrl) not in pass_t:
            continue
        cur = pass_t[(name, ctrl)]
        bt = base_sd["controllers"][ctrl].get("timing") or {}
        for sig in tg.SIGNALS:
            starved = coverage(cur)[sig] < min_share
            bsig = base_signal(bt, sig)
            if bsig is None or sig not in cur["samples"]:
                j = tg.Judgement("n/a", None, None)
            else:
                thr = max(floor, float(bsig.get("threshold") or 0.0))
                j = tg.judge(_as_array(bsig.get("normalized_samples")), cur["samples"][sig],
                             thr, alpha, starved=starved)
            judged.setdefault((name, ctrl, sig), []).append(j)


def timing_rows(name: str, base_sd: Mapping, judged: Mapping[tuple[str, str, str], list],
                first: Mapping[tuple[str, str], dict], shares: Mapping[tuple[str, str], list],
                floor: float, alpha: float, min_share: float) -> list[TimingCheck]:
    """The report rows of one scenario: each (controller, signal) with its confirmed verdict,
    and the subject/reference step ratio (benchmark_set.PAIR) of the first pass (reported,
    never failing)."""
    out = []
    medians: dict[str, tuple[float, float]] = {}
    for ctrl in CONTROLLERS:
        bt = base_sd["controllers"][ctrl].get("timing") or {}
        for sig in tg.SIGNALS:
            js = judged.get((name, ctrl, sig), [])
            bsig = base_signal(bt, sig)
            if not js or bsig is None:
                out.append(TimingCheck(name, ctrl, sig, None, None, None, None, "n/a"))
                continue
            bs = _as_array(bsig.get("normalized_samples"))
            cs = first[(name, ctrl)]["samples"][sig]
            bf, cf = bs[np.isfinite(bs)], cs[np.isfinite(cs)]
            bm = float(np.median(bf)) if bf.size else None
            cm = float(np.median(cf)) if cf.size else None
            if sig == "step" and bm is not None and cm is not None:
                medians[ctrl] = (bm, cm)
            verdicts = [j.verdict for j in js]
            final = tg.confirm(verdicts)
            notes = []
            if verdicts[0] == "slower" and final == "same":
                notes.append("flagged once, not confirmed")
            low = [f"{c[sig]:.0%}" for c in shares[(name, ctrl)] if c[sig] < min_share]
            if low:
                notes.append(f"busy pass(es): {', '.join(low)} of steps unpreempted")
            share_b = bsig.get("coverage", bt.get("cpu_share") if sig == "step" else None)
            if share_b is not None and float(share_b) < min_share:
                notes.append(f"baseline recorded busy ({float(share_b):.0%} of steps "
                             "unpreempted)")
            thr = max(floor, float(bsig.get("threshold") or 0.0))
            out.append(TimingCheck(name, ctrl, sig, bm, cm, js[0].change, js[0].p_value, final,
                                   thr, verdicts, [j.change for j in js], "; ".join(notes)))
    if len(medians) == 2 and all(b > 0 and c > 0 for b, c in medians.values()):
        subj, ref = PAIR.names
        rb = step_time_ratio(medians[subj][0], medians[ref][0])
        rc = step_time_ratio(medians[subj][1], medians[ref][1])
        rows = {t.subject: t for t in out if t.signal == "step"}
        if any(rows[c].passes[0] == "busy" for c in CONTROLLERS):
            out.append(TimingCheck(name, PAIR_LABEL, "step", rb, rc, None, None, "busy",
                                   note="a controller's timing was not judged"))
        else:
            ch = [rows[c].change for c in CONTROLLERS]
            change = None if None in ch else (1.0 + ch[0]) / (1.0 + ch[1]) - 1.0
            ps = [rows[c].p_value for c in CONTROLLERS if rows[c].p_value is not None]
            p = min(ps) if ps else None
            moved = (change is not None and abs(change) > floor and p is not None
                     and p < alpha)
            out.append(TimingCheck(name, PAIR_LABEL, "step", rb, rc, change, p,
                                   "moved" if moved else "same", floor))
    return out
