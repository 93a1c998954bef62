"""evaluation/band_exit.py: a loop lost for good, and what is not a loss."""

from __future__ import annotations

import math

import numpy as np

from hftpc_bench.evaluation.band_exit import LOST_MIN_STEPS, band_lost

TS = 0.1
T = np.arange(100) * TS


def test_an_error_that_leaves_the_band_for_good_is_lost_from_its_last_exit():
    e = np.where(T < 6.0, 0.01, 0.5)
    e[20] = 0.3  # an earlier excursion it came back from
    failed = T >= 7.0
    certified = np.where(T >= 6.5, 0.0, 1.0)
    lost = band_lost(T, e, 0.02, TS, failed, certified)
    assert math.isclose(lost["t_s"], 6.0) and lost["steps"] == 40
    assert math.isclose(lost["duration_s"], 4.0) and lost["peak_abs_error"] == 0.5
    assert lost["failed_steps"] == 30 and lost["uncertified_steps"] == 35
    assert lost["entered"]


def test_ending_inside_the_band_or_a_short_last_excursion_is_not_lost():
    assert band_lost(T, np.full(100, 0.01), 0.02, TS) == {}
    e = np.full(100, 0.01)
    e[-3:] = 0.5  # 3 samples: fewer than LOST_MIN_STEPS and < 10 % of the run
    assert 3 < LOST_MIN_STEPS and band_lost(T, e, 0.02, TS) == {}
    e[-9:] = 0.5  # 9 samples, 0.9 s of a 10 s run: under 10 %
    assert band_lost(T, e, 0.02, TS) == {}
    e[-10:] = 0.5  # 1.0 s: 10 %
    assert band_lost(T, e, 0.02, TS)["steps"] == 10


def test_never_in_the_band_and_a_diverged_tail():
    lost = band_lost(T, np.full(100, 1.0), 0.02, TS)
    assert lost["t_s"] == 0.0 and not lost["entered"] and lost["steps"] == 100
    e = np.where(T < 5.0, 0.0, np.nan)  # a non-finite error is outside the band
    lost = band_lost(T, e, 0.02, TS)
    assert math.isclose(lost["t_s"], 5.0) and math.isnan(lost["peak_abs_error"])
    assert band_lost(T[:0], e[:0], 0.02, TS) == {}
    assert band_lost(T, e, float("nan"), TS) == {}
