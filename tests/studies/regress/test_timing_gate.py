"""The timing gate's statistics on fixed arrays (regress/timing_gate.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.studies.regress import timing_gate as tg


def test_timing_judgement_needs_both_threshold_and_significance() -> None:
    rng = np.random.default_rng(0)
    base = 1.0 + 0.05 * rng.random(60)
    assert tg.judge(base, base * 1.02, 0.25, 0.01).verdict == "same"
    slow = tg.judge(base, base * 2.0, 0.25, 0.01)
    assert slow.verdict == "slower" and slow.change == pytest.approx(1.0)
    assert tg.judge(base, base * 0.5, 0.25, 0.01).verdict == "faster"
    # the pair's own threshold: a 40 % move is flagged at 25 % but not at 60 %
    assert tg.judge(base, base * 1.4, 0.25, 0.01).verdict == "slower"
    assert tg.judge(base, base * 1.4, 0.60, 0.01).verdict == "same"
    # a big move on too few samples is not significant
    assert tg.judge(base[:3], base[:3] * 1.5, 0.25, 0.01).verdict == "same"
    assert tg.judge(base, base * 2.0, 0.25, 0.01, starved=True).verdict == "busy"
    assert tg.judge(base, np.full(60, np.nan), 0.25, 0.01).verdict == "n/a"
    # every sample dropped as preempted: busy (re-measured), not "nothing to judge"
    assert tg.judge(base, np.full(60, np.nan), 0.25, 0.01, starved=True).verdict == "busy"
    assert tg.judge(np.full(60, np.nan), base, 0.25, 0.01, starved=True).verdict == "n/a"


def test_confirmation_rule() -> None:
    c = tg.confirm
    assert c(["same"]) == "same" and c(["faster"]) == "faster"
    assert c(["slower", "slower"]) == "slower"
    assert c(["slower", "same"]) == "same"
    assert c(["busy", "slower", "slower"]) == "slower"
    assert c(["slower", "busy", "slower"]) == "slower"
    assert c(["slower", "busy", "busy"]) == "unconfirmed"
    assert c(["busy", "busy", "busy"]) == "busy"
    assert c(["n/a"]) == "n/a"
    assert tg.needs_another_pass(["slower"]) and tg.needs_another_pass(["busy"])
    assert not tg.needs_another_pass(["same"]) and not tg.needs_another_pass(
        ["slower", "slower"])


def test_threshold_follows_the_spread_of_unchanged_passes() -> None:
    rng = np.random.default_rng(1)
    base = 1.0 + rng.random(50)
    quiet = [base * (1 + 0.01 * rng.random(50)) for _ in range(4)]
    noisy = [base * (1 + 0.01 * rng.random(50)) * f for f in (1.0, 1.2, 0.9, 1.1)]
    assert tg.noise_threshold(tg.pass_changes(quiet)) == tg.DEFAULT_FLOOR
    ch = tg.pass_changes(noisy)
    assert len(ch) == 4 and max(abs(v) for v in ch) > 0.1
    assert tg.noise_threshold(ch) == pytest.approx(3 * max(abs(v) for v in ch))
    assert np.allclose(tg.pooled([base, base * 3, base * 2]), base * 2)


def test_ratio_of_medians_over_the_steps_both_sides_timed() -> None:
    ref = np.array([1.0, 2.0, 3.0, np.nan, 100.0])
    cur = np.array([2.0, 4.0, 6.0, 5.0, np.nan])
    assert tg.ratio_of_medians(cur, ref) == pytest.approx(1.0)  # steps 0..2 only
    assert tg.unpaired_ratio_of_medians(cur, ref) == pytest.approx(4.5 / 2.5 - 1.0)
    assert tg.ratio_of_medians(np.array([1.0, np.nan]), np.array([1.0, 2.0])) is None
    j = tg.judge(ref[:3], cur[:3] * 1.0, 0.15, 0.5, statistic=tg.ratio_of_medians)
    assert j.change == pytest.approx(1.0)


def test_a_pair_needs_another_pass_when_flagged_once_or_not_judged_at_all() -> None:
    assert tg.pair_needs_another_pass({"step": ["slower"], "solve": ["same"]})
    assert tg.pair_needs_another_pass({"step": ["busy"], "solve": ["busy"]})
    assert tg.pair_needs_another_pass({"step": ["busy"], "solve": ["n/a"]})
    assert not tg.pair_needs_another_pass({"step": ["same"], "solve": ["busy"]})
    assert not tg.pair_needs_another_pass({"step": ["slower", "slower"], "solve": ["busy"]})
    assert not tg.pair_needs_another_pass({"step": ["n/a"], "solve": ["n/a"]})
