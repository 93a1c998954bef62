"""The sweep file: key paths, axis cells, points and seeds, validation messages.

Loading validates every point's scenario; the slow cases build the hybrid arm's points.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.studies.sweep.spec import Axis, apply_override, load_sweep, parse_key_path

from ...conftest import ROOT, scenario_path

KOTHARE = scenario_path("kothare1996_constrained")
ARM = scenario_path("hybrid_arm")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path



# ----------------------------------------------------------------------------- pure parts


def test_key_paths_parse_and_apply():
    assert parse_key_path("faults[2].magnitude") == ("faults", 2, "magnitude")
    assert parse_key_path("model.modes[0].A[1][0]") == ("model", "modes", 0, "A", 1, 0)
    assert parse_key_path("controllers.qp-mpc.horizon") == ("controllers", "qp-mpc", "horizon")
    for bad in ("", "faults[x].onset", "a..b", "faults[-1]"):
        with pytest.raises(ValueError):
            parse_key_path(bad)
    doc = {"faults": [{"onset": 1.0}], "plant": {"parameters": {}}}
    apply_override(doc, ("faults", 0, "onset"), 2.5)
    apply_override(doc, ("plant", "parameters", "mass_scale"), 1.1)  # a new leaf is allowed
    assert doc == {"faults": [{"onset": 2.5}], "plant": {"parameters": {"mass_scale": 1.1}}}
    with pytest.raises(ValueError, match=r"'faults\[3\]' does not exist: 'faults' has 1"):
        apply_override(doc, ("faults", 3, "onset"), 1.0)
    with pytest.raises(ValueError, match="'plantz' is not in the base scenario"):
        apply_override(doc, ("plantz", "x"), 1.0)


def test_axis_cells_have_one_type_per_column():
    assert [Axis("k", ("k",), "grid", (1, 2.5), 0).cell(v) for v in (1, 2.5)] == [1.0, 2.5]
    assert Axis("k", ("k",), "grid", (1, 2), 0).cell(2) == 2
    assert Axis("k", ("k",), "grid", ("a", "b"), 0).cell("a") == "a"
    mixed = Axis("k", ("k",), "random", ("a", 1, [1, 2]), 0)
    assert [mixed.cell(v) for v in mixed.values] == ['"a"', "1", "[1, 2]"]


@pytest.mark.slow
def test_points_seeds_and_task_ids(tmp_path):
    f = _write(tmp_path / "mc.yaml", f"""\
name: mc
base: {ARM}
controllers: [hftpc, qp-mpc]
seed: 5
set: {{controllers.hftpc.delay_method: lk}}
axes:
  - key: faults[2].magnitude
    values: [0.35, 0.55]
  - key: plant.parameters.mass_scale
    random: {{low: 0.9, high: 1.1, count: 3}}
  - key: faults[1].onset
    random: {{choices: [1.2, 1.6], count: 3}}
""")
    sw = load_sweep(f)
    assert len(sw.points) == 2 * 3 and len(sw.tasks) == 12
    assert sw.fixed == ((("controllers", "hftpc", "delay_method"), "lk"),)
    masses = sw.axes[1].values
    assert len(masses) == 3 and all(0.9 <= m <= 1.1 for m in masses)
    assert set(sw.axes[2].values) <= {1.2, 1.6}
    # every grid value meets the same Monte Carlo samples (common random numbers)
    assert [p.values[1] for p in sw.points[:3]] == [p.values[1] for p in sw.points[3:]]
    # per-point seeds: SeedSequence(master).spawn(n_points); shared by both controllers
    by_ctrl = {c: [t.point.seed for t in sw.tasks if t.controller == c]
               for c in sw.controllers}
    assert by_ctrl["hftpc"] == by_ctrl["qp-mpc"]
    assert len(set(by_ctrl["hftpc"])) == 6
    expect = np.random.SeedSequence(5).spawn(6)[4].generate_state(1, dtype=np.uint64)[0] >> 1
    assert sw.points[4].seed == int(expect)
    # stable ids: same file -> same ids and draws; other steps -> other ids
    again = load_sweep(f)
    assert [t.task_id for t in again.tasks] == [t.task_id for t in sw.tasks]
    assert again.axes[1].values == masses
    assert len({t.task_id for t in sw.tasks}) == 12
    assert not {t.task_id for t in load_sweep(f, steps=50).tasks} & {t.task_id for t in sw.tasks}


def test_seed_axis_is_the_point_seed(tmp_path):
    f = _write(tmp_path / "s.yaml", f"""\
name: s
base: {KOTHARE}
controllers: [qp-mpc]
axes:
  - key: seed
    values: [3, 4]
""")
    sw = load_sweep(f)
    assert sw.seed_from_axis and [p.seed for p in sw.points] == [3, 4]


def test_the_sweeps_pair_from_the_file_the_command_line_or_the_base(tmp_path):
    from hftpc_bench.studies.sweep.store import plan_doc

    text = f"""\
name: s
base: {KOTHARE}
controllers: [qp-mpc, hftpc]
COMPARE
axes:
  - key: seed
    values: [3]
"""
    f = _write(tmp_path / "s.yaml", text.replace("COMPARE", ""))
    assert load_sweep(f).compare is None and "compare" not in plan_doc(load_sweep(f))
    assert load_sweep(f, compare="qp-mpc,hftpc").compare == ("qp-mpc", "hftpc")
    with pytest.raises(InputError, match="not among the sweep's controllers") as err:
        load_sweep(f, compare="robust-qp-mpc,hftpc")
    assert err.value.key == "--compare"
    f = _write(tmp_path / "s.yaml", text.replace(
        "COMPARE", "compare: {subject: qp-mpc, reference: hftpc}"))
    assert plan_doc(load_sweep(f))["compare"] == ["qp-mpc", "hftpc"]
    f = _write(tmp_path / "s.yaml", text.replace(
        "COMPARE", "compare: {subject: qp-mpc, reference: robust-qp-mpc}"))
    with pytest.raises(InputError, match="the reference 'robust-qp-mpc'") as err:
        load_sweep(f)
    assert (err.value.key, err.value.line) == ("compare.reference", 4)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("body, where, what", [
    ("controllers: [qp-mpc]\naxes:\n  - key: seed\n    valuez: [1]\n",
     ":6, key 'axes[0].valuez'", "unknown key 'valuez' (did you mean 'values'?)"),
    ("controllers: [qp-mpc]\nworkers: 2\naxes:\n  - key: seed\n    values: [1]\n",
     ":4, key 'workers'", "unknown key 'workers'"),
    ("controllers: [qp-mpc]\naxes:\n  - key: faults[7].magnitude\n    values: [0.3]\n",
     ":5, key 'axes[0].key'", "'faults[7]' does not exist: 'faults' has 3 entries"),
    ("controllers: [qp-mpc]\naxes:\n  - key: plant.parameterz.m\n    values: [1.0]\n",
     ":5, key 'axes[0].key'", "'plant.parameterz' is not in the base scenario"),
    ("controllers: [qp-mpc]\naxes:\n  - key: faults[2].magnitude\n    values: [0.3, 1.5]\n",
     ":6, key 'axes[0].values[1]'",
     "axis 'faults[2].magnitude' = 1.5 makes the scenario invalid: "),
    ("controllers: [qp-mpc]\naxes:\n  - key: plant.parameters.mass_scal\n    values: [1.0]\n",
     ":6, key 'axes[0].values[0]'", "unknown parameter(s) mass_scal"),
    ("controllers: [qp-mpc, lqr]\naxes:\n  - key: seed\n    values: [1]\n",
     ":3, key 'controllers[1]'", "unknown controller 'lqr'"),
    ("controllers: [qp-mpc]\naxes:\n  - key: seed\n"
     "    random: {low: 0, high: 9, integer: true, count: 2}\n"
     "  - key: faults[0].magnitude\n    random: {low: 0, high: 0.5, count: 3}\n",
     ":8, key 'axes[1].random.count'", "need the same count"),
])
@pytest.mark.slow
def test_bad_sweep_file_exits_2_and_runs_nothing(tmp_path, body, where, what):
    f = _write(tmp_path / "bad.yaml", f"name: bad\nbase: {ARM}\n{body}")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 2, res.output
    assert f"{f}{where}" in res.stderr, res.stderr
    assert what in res.stderr, res.stderr
    assert "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.slow
def test_invalid_value_names_sweep_and_scenario(tmp_path):
    f = _write(tmp_path / "bad.yaml", f"""\
name: bad
base: {ARM}
controllers: [qp-mpc]
axes:
  - key: model.delay.max
    values: [2, 1]
""")
    with pytest.raises(InputError) as info:
        load_sweep(f)
    msg = str(info.value)
    assert msg.startswith(f"{f}:6, key 'axes[0].values[1]': axis 'model.delay.max' = 1")
    assert f"{ARM}:" in msg and "outside the model's bounds" in msg


@pytest.mark.slow
def test_axes_are_validated_together(tmp_path):
    """Only the combination decides: onset 4.0 is fine with end 5.0, though not with 3.8."""
    def sweep(onsets: str, ends: str) -> Path:
        return _write(tmp_path / "pair.yaml", f"""\
name: pair
base: {ARM}
controllers: [qp-mpc]
axes:
  - key: faults[1].onset
    values: {onsets}
  - key: faults[1].end
    values: {ends}
""")

    assert len(load_sweep(sweep("[4.0]", "[5.0]")).points) == 1
    with pytest.raises(InputError) as info:  # (2.0, 1.8): each alone is valid, not both
        load_sweep(sweep("[1.0, 2.0]", "[1.8, 3.0]"))
    msg = str(info.value)
    assert ":4, key 'axes'" in msg
    assert "the point faults[1].onset = 2.0, faults[1].end = 1.8 makes" in msg
    assert "fault end must be after its onset" in msg


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_sweeps_load(path: Path):
    sweep = load_sweep(path)
    assert sweep.points and sweep.controllers
    if path.name == "pendulum_reblend.yaml":  # the tolerance study: one seed for all points
        assert {pt.seed for pt in sweep.points} == {0} and len(sweep.points) == 4
