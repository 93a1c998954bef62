"""The shared drawing kit: axis labels from the scenario, plain log ticks."""

from __future__ import annotations

import pytest

from hftpc_bench.reporting.canvas import log_ticks, new_figure, output_unit, signal_label

META = {"labels": {"names": {"inputs": ["torque"], "outputs": ["angle"]},
                   "units": {"inputs": ["N m"], "outputs": ["rad"]}}}


def test_labels_come_from_the_scenario():
    assert signal_label(META, "inputs", 0, "u") == "torque (N m)"
    assert signal_label(META, "states", 1, "x") == "x_1"  # no name given
    assert output_unit(META) == "rad"


@pytest.mark.slow
@pytest.mark.parametrize("lo, hi", [(0.05, 30.0), (1.0, 4.0)])
def test_log_ticks_are_plain_numbers(lo, hi):
    fig, axes = new_figure(1, 1)
    ax = axes[0, 0]
    ax.plot([0, 1], [lo, hi])
    ax.set_yscale("log")
    log_ticks(ax)
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and all("times" not in s and "^" not in s for s in labels)
    assert all(float(s) > 0 for s in labels)
    if hi == 4.0:
        assert "2" in labels  # 1-2-5 within a decade
