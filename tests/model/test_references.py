"""Reference tables: the array evaluation equals the scalar definition at every sample."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.model.records import ReferenceSpec, SchedulePhase, Switching
from hftpc_bench.model.references import reference_table, reference_value
from hftpc_bench.model.switching import schedule_phase, schedule_phases

SCHEDULE = (SchedulePhase(0, 1.3), SchedulePhase(1, 0.7), SchedulePhase(0, 2.0))


@pytest.mark.parametrize("repeat", [True, False])
def test_schedule_phases_equal_the_scalar_rule(repeat: bool) -> None:
    sw = Switching(kind="schedule", schedule=SCHEDULE, repeat=repeat)
    t = np.concatenate([np.arange(2000) * 0.01, [1.3, 2.0, 4.0, 1.3 - 1e-12, 4.0 + 1e-13]])
    got = schedule_phases(sw, t)
    assert got.tolist() == [schedule_phase(sw, float(x)) for x in t]
    assert set(got.tolist()) == {0, 1, 2}


@pytest.mark.parametrize("spec", [
    ReferenceSpec("constant", value=0.3),
    ReferenceSpec("step", value=1.0, final=-2.0, time=0.35),
    ReferenceSpec("sine", amplitude=0.4, frequency=0.7, offset=0.1),
    ReferenceSpec("raised_cosine", amplitude=0.25, frequency=0.5, offset=-0.2),
    ReferenceSpec("phases", phase_values=(1.0, -1.0, 0.5)),
], ids=lambda s: s.kind)
def test_reference_table_equals_the_scalar_definition(spec: ReferenceSpec) -> None:
    sw = Switching(kind="schedule", schedule=SCHEDULE, repeat=True)
    Ts, steps = 0.03, 500
    table = reference_table((spec, spec), sw, Ts, steps)
    ref = np.array([reference_value(spec, k * Ts, sw) for k in range(steps)])
    assert table.shape == (steps, 2)
    np.testing.assert_array_equal(table[:, 0], ref)
    np.testing.assert_array_equal(table[:, 1], ref)
