"""The statistics of regress's timing gate, on fixed arrays of per-step samples.

Kept apart from how the samples are measured and selected (measure.py, timing.py), so each
part can change alone. Everything here is a pure function of numbers: the threshold a pair
needs from the spread of repeated unchanged passes, the verdict of one pass, and the
confirmation rule over the passes of one pair.

* One pass: a signal (the whole controller step, or the solver's own time inside it) is
  "slower" when the median over steps of current/baseline (steps paired by index) exceeds
  the pair's threshold AND a Mann-Whitney U test says the two sample sets differ (p <
  alpha); "busy" when the closed loop was starved of CPU, so its times measure neighbours.
* The threshold of a (pair, signal): `NOISE_FACTOR` times the largest leave-one-out change
  seen between the unchanged passes recorded with the baseline, never below a floor. It is
  also the smallest slowdown the gate detects for that pair.
* Confirmation: a signal fails only when the first two judged (not busy) passes both say
  "slower"; busy passes are re-measured, not counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

SIGNALS: tuple[str, ...] = ("step", "solve")
#: threshold = max(floor, NOISE_FACTOR * largest unchanged-pass change)
NOISE_FACTOR = 3.0
DEFAULT_FLOOR = 0.25
DEFAULT_ALPHA = 0.01
#: the final verdicts that say "could not judge" (counted and printed, never failing)
UNJUDGED = frozenset({"busy", "unconfirmed"})


@dataclass(frozen=True)
class Judgement:
    """One signal of one pair in one pass."""

    verdict: str  # same | slower | faster | busy | n/a
    change: float | None  # median over steps of current/baseline - 1
    p_value: float | None


def mwu_p(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sided Mann-Whitney U p-value (asv's test), None on fewer than 2 samples."""
    from scipy.stats import mannwhitneyu

    if a.size < 2 or b.size < 2:
        return None
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def paired_change(cur: np.ndarray, base: np.ndarray) -> float | None:
    """Median over steps of cur_k / base_k - 1 (steps paired by index), else None.

    The deterministic gates make both step sequences the same, so pairing compares each
    step with itself; that is stable where a median of pooled times is not (hftpc's times
    are bimodal where some steps skip the solve).
    """
    if cur.shape != base.shape:
        return None
    ok = np.isfinite(cur) & np.isfinite(base) & (base > 0)
    if np.count_nonzero(ok) < 2:
        return None
    return float(np.median(cur[ok] / base[ok])) - 1.0


def change_of(cur: np.ndarray, base: np.ndarray) -> float | None:
    """The paired change, or the change of the medians when the step sequences differ."""
    c = paired_change(cur, base)
    if c is not None:
        return c
    cf, bf = cur[np.isfinite(cur)], base[np.isfinite(base)]
    if cf.size < 2 or bf.size < 2:
        return None
    bm = float(np.median(bf))
    return float(np.median(cf)) / bm - 1.0 if bm > 0 else None


def ratio_of_medians(cur: np.ndarray, ref: np.ndarray) -> float | None:
    """median(cur) / median(ref) - 1 over the steps both have a sample for (the A/B gate's
    statistic: both sides ran the same steps), else None."""
    if cur.shape != ref.shape:
        return unpaired_ratio_of_medians(cur, ref)
    ok = np.isfinite(cur) & np.isfinite(ref)
    return unpaired_ratio_of_medians(cur[ok], ref[ok])


def unpaired_ratio_of_medians(cur: np.ndarray, ref: np.ndarray) -> float | None:
    """median(cur) / median(ref) - 1 over each side's own samples (step sequences differ)."""
    cf, rf = cur[np.isfinite(cur)], ref[np.isfinite(ref)]
    if cf.size < 2 or rf.size < 2:
        return None
    rm = float(np.median(rf))
    return float(np.median(cf)) / rm - 1.0 if rm > 0 else None


def judge(base: np.ndarray, cur: np.ndarray, threshold: float, alpha: float, *,
          starved: bool = False,
          statistic: Callable[[np.ndarray, np.ndarray], float | None] = change_of
          ) -> Judgement:
    """One pass of one signal: `statistic(cur, base)` (the change) beyond `threshold` AND
    significance (MWU)."""
    base, cur = np.asarray(base, float), np.asarray(cur, float)
    bf, cf = base[np.isfinite(base)], cur[np.isfinite(cur)]
    if bf.size < 2:  # nothing to compare with, however often it is measured
        return Judgement("n/a", None, None)
    change = statistic(cur, base) if cf.size >= 2 else None
    p = mwu_p(cf, bf)
    if starved:  # also when every sample was dropped as preempted: re-measure
        return Judgement("busy", change, p)
    if cf.size < 2:
        return Judgement("n/a", None, None)
    verdict = "same"
    if change is not None and abs(change) > threshold and p is not None and p < alpha:
        verdict = "slower" if change > 0 else "faster"
    return Judgement(verdict, change, p)


def confirm(verdicts: Sequence[str]) -> str:
    """The final verdict of a signal from its per-pass verdicts, in measuring order.

    Busy passes are skipped. The first judged pass decides unless it says "slower"; then the
    next judged pass must say "slower" too ("slower": confirmed), else the flag was noise
    ("same"). No judged pass: "busy"; flagged once with no judged pass after it:
    "unconfirmed". Both of these are counted as not judged.
    """
    judged = [v for v in verdicts if v not in ("busy", "n/a")]
    if not judged:
        return "n/a" if verdicts and all(v == "n/a" for v in verdicts) else "busy"
    if judged[0] != "slower":
        return judged[0]
    if len(judged) < 2:
        return "unconfirmed"
    return "slower" if judged[1] == "slower" else "same"


def needs_another_pass(verdicts: Sequence[str]) -> bool:
    """Whether one more pass could change the final verdict (flagged or busy so far)."""
    return confirm(verdicts) in UNJUDGED


def pair_needs_another_pass(per_signal: Mapping[str, Sequence[str]]) -> bool:
    """Whether one more pass could change a pair's outcome (the A/B gate): a signal flagged
    once and not yet re-judged, or no signal judged at all (busy). A busy wall-time `solve`
    beside a judged `step` (CPU time, which includes the solve) does not need one."""
    finals = [confirm(v) for v in per_signal.values()]
    if "unconfirmed" in finals:
        return True
    return "busy" in finals and all(f in UNJUDGED or f == "n/a" for f in finals)


def pooled(passes: Sequence[np.ndarray]) -> np.ndarray:
    """The baseline's samples: each step's median over the unchanged passes."""
    a = np.vstack([np.asarray(p, float) for p in passes])
    out = np.full(a.shape[1], np.nan)
    fin = np.isfinite(a).any(axis=0)
    out[fin] = np.nanmedian(a[:, fin], axis=0)
    return out


def pass_changes(passes: Sequence[np.ndarray]) -> list[float]:
    """Each unchanged pass against the median of the others (leave one out): the changes
    the gate would see with nothing changed."""
    out = []
    for i, p in enumerate(passes):
        rest = [q for j, q in enumerate(passes) if j != i]
        if not rest:
            continue
        c = change_of(np.asarray(p, float), pooled(rest))
        if c is not None and math.isfinite(c):
            out.append(c)
    return out


def noise_threshold(changes: Sequence[float], floor: float = DEFAULT_FLOOR,
                    factor: float = NOISE_FACTOR) -> float:
    """The pair's threshold: `factor` times the largest unchanged change, at least `floor`."""
    spread = max((abs(c) for c in changes), default=0.0)
    return max(float(floor), factor * spread)
