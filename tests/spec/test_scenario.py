"""Scenario files: the shipped ones validate; each malformed input names file, key, line."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import DimensionError, InputError
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text
from tests.conftest import SCENARIOS
from tests.scenario_text import MINIMAL


def all_shipped():
    return sorted(p for p in SCENARIOS.rglob("*.yaml") if p.name != "set.yaml")


@pytest.mark.parametrize("path", all_shipped(), ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    sc = load_scenario(path)
    assert sc.steps > 0 and sc.Ts > 0
    assert sc.model.n == sc.x0.shape[0]


def test_minimal_document_builds_frozen_records():
    sc = load_scenario_text(MINIMAL)
    assert sc.model.n == 2 and sc.model.m == 1 and sc.model.p == 1
    with pytest.raises(ValueError):
        sc.model.modes[0].A[0, 0] = 5.0  # read-only arrays
    assert np.isinf(sc.model.bounds.u_max).all()


def _err(text: str) -> InputError:
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="bad.yaml")
    return info.value


def test_yaml_syntax_error_has_line():
    e = _err(MINIMAL + "  bounds: [1, 2\n")
    assert e.file == "bad.yaml" and e.line is not None and "syntax" in str(e)


def test_unknown_key_is_named_with_line_and_suggestion():
    text = MINIMAL + "controllers:\n  qp-mpc:\n    horizn: 10\n"
    e = _err(text)
    assert e.key == "controllers.qp-mpc.horizn"
    assert e.line == text.splitlines().index("    horizn: 10") + 1
    assert "did you mean 'horizon'" in str(e)


def test_mismatched_B_dimension():
    text = MINIMAL.replace("A: [[1.0, 0.1], [0.0, 0.9]]", "A: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]")
    text = text.replace("B: [[0.0], [0.1]]", "B: [[0.0], [0.1]]")
    e = _err(text)
    assert isinstance(e, DimensionError)
    assert e.key == "model.modes[0].B" and e.line == 7
    assert "expected (3, m)" in str(e)


def test_non_symmetric_Q0():
    e = _err(MINIMAL.replace("Q0: [[1.0, 0.0], [0.0, 1.0]]", "Q0: [[1.0, 0.5], [0.0, 1.0]]"))
    assert e.key == "model.weights.Q0" and "symmetric" in str(e) and e.line == 10


def test_indefinite_R0():
    e = _err(MINIMAL.replace("R0: 1.0", "R0: -1.0"))
    assert e.key == "model.weights.R0" and "positive definite" in str(e)


def test_negative_sample_time():
    e = _err(MINIMAL.replace("Ts: 0.1", "Ts: -0.1"))
    assert e.key == "Ts" and e.line == 2 and "> 0" in str(e)


def test_fault_on_missing_actuator():
    text = MINIMAL.replace("B: [[0.0], [0.1]]", "B: [[0.0, 1.0], [0.1, 0.0]]")
    text = text.replace("R0: 1.0", "R0: [[1.0, 0.0], [0.0, 1.0]]")
    text += "faults:\n  - {target: actuator, index: 2, kind: loe, onset: 0.5, magnitude: 0.3}\n"
    e = _err(text)
    assert e.key == "faults[0].index" and "2 actuators" in str(e)
    assert e.line == text.splitlines().index(
        "  - {target: actuator, index: 2, kind: loe, onset: 0.5, magnitude: 0.3}") + 1


def test_fault_onset_past_end():
    text = MINIMAL + ("faults:\n"
                      "  - {target: actuator, index: 0, kind: loe, onset: 50, magnitude: 0.3}\n")
    e = _err(text)
    assert e.key == "faults[0].onset" and "past the end" in str(e)


def test_stuck_applies_to_actuators_only():
    ok = MINIMAL + ("faults:\n"
                    "  - {target: actuator, index: 0, kind: stuck, onset: 0.5, end: 1.0}\n")
    assert load_scenario_text(ok, file="x.yaml").faults[0].kind == "stuck"
    e = _err(MINIMAL + "faults:\n  - {target: sensor, index: 0, kind: stuck, onset: 0.5}\n")
    assert e.key == "faults[0].kind" and "freeze" in str(e)


def test_missing_required_key():
    e = _err(MINIMAL.replace("Ts: 0.1\n", ""))
    assert e.key == "Ts" and "missing" in str(e)


def test_delay_bounds_min_above_max():
    e = _err(MINIMAL.replace("  weights:", "  delay: {min: 3, max: 1}\n  weights:"))
    assert e.key == "model.delay.min"


def test_bounds_min_above_max():
    e = _err(MINIMAL.replace("  weights:", "  bounds: {u_min: [2.0], u_max: [1.0]}\n  weights:"))
    assert "min > max" in str(e)


def test_duplicate_key_rejected():
    e = _err(MINIMAL + "steps: 30\n")
    assert e.key == "steps" and "duplicate" in str(e)


def test_memberships_must_sum_to_one():
    two_modes = MINIMAL.replace("  weights:", """    - A: [[1.0, 0.1], [0.0, 0.8]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0]]
  switching:
    kind: fuzzy
    memberships:
      - {shape: sigmoid, center: 0.0, slope: 2.0}
      - {shape: gaussian, center: 0.0, width: 1.0}
  weights:""")
    e = _err(two_modes)
    assert e.key == "model.switching.memberships" and "sum to one" in str(e)
    assert e.line == two_modes.splitlines().index("    memberships:") + 1
    ok = two_modes.replace("{shape: gaussian, center: 0.0, width: 1.0}", "{shape: complement}")
    assert load_scenario_text(ok).model.switching.kind == "fuzzy"


def test_reference_dimension():
    e = _err(MINIMAL + "reference:\n  - {kind: constant, value: 1}\n"
             "  - {kind: constant, value: 2}\n")
    assert e.key == "reference" and "1 reference" in str(e)


def test_unknown_solver_name():
    e = _err(MINIMAL + "controllers:\n  qp-mpc: {qp_solver: nosuch}\n")
    assert e.key == "controllers.qp-mpc.qp_solver" and "installed" in str(e)


def test_cli_validate_exit_codes(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text(MINIMAL)
    bad = tmp_path / "bad.yaml"
    bad.write_text(MINIMAL.replace("Ts: 0.1", "Ts: 0"))
    runner = CliRunner()
    res = runner.invoke(app, ["validate", "--no-design", str(good)])
    assert res.exit_code == 0 and res.output.count("\n") == 1 and res.output.startswith("OK")
    res = runner.invoke(app, ["validate", "--no-design", str(good), str(bad)])
    assert res.exit_code == 2
    assert f"{bad}:2" in res.output and "key 'Ts'" in res.output
    assert "Traceback" not in res.output


def test_servo_uncontrollable_mode_reported_in_plain_words():
    from hftpc_bench.model.diagnostics import diagnose

    d = diagnose(load_scenario(SCENARIOS / "servo_network.yaml"))
    text = " ".join(d.warnings)
    assert "mode2" in text and "not controllable" in text and "not stabilizable" in text


def test_continuous_model_is_zoh_discretized():
    from scipy.linalg import expm

    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    Ac = np.array([[0, 1, 0, 0], [18.419277, 0, 0, 0], [0, 0, 0, 1], [-2.479518, 0, 0, 0]])
    np.testing.assert_allclose(sc.model.modes[0].A, expm(Ac * 0.03), rtol=1e-9, atol=1e-12)


def test_a_typo_of_a_required_key_is_pointed_at():
    text = MINIMAL.replace("steps: 20", "stepz: 20")
    e = _err(text)
    assert e.key == "stepz" and e.line == 3
    assert "missing required key 'steps'" in str(e) and "did you mean 'steps'" in str(e)


def test_a_nested_look_alike_typo_is_named_with_a_suggestion():
    e = _err(MINIMAL.replace("    Q0:", "    Qo:"))  # letter o for the digit 0
    assert e.key == "model.weights.Qo"
    assert "missing required key 'Q0'" in str(e) and "found 'Qo': did you mean 'Q0'?" in str(e)


def test_a_missing_yml_names_the_yaml_beside_it(tmp_path):
    (tmp_path / "arm.yaml").write_text(MINIMAL, encoding="utf-8")
    with pytest.raises(InputError, match=r"no such file \(did you mean '.*arm\.yaml'\?\)"):
        load_scenario(tmp_path / "arm.yml")
    with pytest.raises(InputError) as info:  # no sibling: no guess
        load_scenario(tmp_path / "other.yml")
    assert "did you mean" not in str(info.value)


def test_a_test_set_typo_gets_a_suggestion():
    from hftpc_bench.spec.testsets import resolve_set

    with pytest.raises(InputError, match="did you mean 'literature'"):
        resolve_set("literatur")


def test_signal_names_and_units_are_checked_and_leave_the_hash_alone():
    labelled = MINIMAL.replace("  weights:", "  names: {states: [angle, rate], inputs: [torque]}\n"
                               "  units: {states: [rad, rad/s], outputs: [rad]}\n  weights:")
    sc, plain = load_scenario_text(labelled), load_scenario_text(MINIMAL)
    assert sc.labels.names_of("states", 2) == ["angle", "rate"]
    assert sc.labels.names_of("outputs", 1) == ["y_0"]  # filled in
    assert sc.labels.units_of("inputs", 1) == [""] and sc.labels.units_of("outputs", 1) == ["rad"]
    assert sc.content_hash == plain.content_hash  # labels change no result
    e = _err(MINIMAL.replace("  weights:", "  names: {inputs: [a, b]}\n  weights:"))
    assert isinstance(e, DimensionError) and e.key == "model.names.inputs"
    assert "2 names for 1 inputs" in str(e)


@pytest.mark.slow
def test_shipped_scenarios_by_name(tmp_path, monkeypatch):
    from hftpc_bench.spec.scenario import resolve_shipped, shipped_names

    monkeypatch.chdir(tmp_path)  # names work from anywhere, not only the checkout
    names = shipped_names()
    assert {"hybrid_arm", "servo_network", "validation/kothare1996_angular"} <= set(names)
    assert resolve_shipped("hybrid_arm") == names["hybrid_arm"]
    assert resolve_shipped("kothare1996_angular") == names["validation/kothare1996_angular"]
    assert load_scenario("hybrid_arm").name == load_scenario(SCENARIOS / "hybrid_arm.yaml").name
    with pytest.raises(InputError, match="did you mean 'hybrid_arm'"):
        resolve_shipped("hybrid_armz")
