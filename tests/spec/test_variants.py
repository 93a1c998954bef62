"""Labelled controller variants in a scenario's `controllers:` (spec/variants.py)."""

from __future__ import annotations

import textwrap

import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text
from tests.conftest import SCENARIOS
from tests.scenario_text import MINIMAL

BASE = MINIMAL  # the minimal scenario (tests/scenario_text.py), without controllers


def _doc(controllers: str) -> str:
    return BASE + "controllers:\n" + textwrap.indent(textwrap.dedent(controllers), "  ")


def _err(text: str) -> InputError:
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="bad.yaml")
    return info.value


def test_a_variant_takes_its_bases_section_and_its_own_keys():
    sc = load_scenario_text(_doc("""\
        run: [qp-mpc, plain]
        qp-mpc: {horizon: 7}
        plain: {base: qp-mpc, fault_accommodation: none}
        """))
    assert sc.controllers == ("qp-mpc", "plain")
    assert sc.variants == (("plain", "qp-mpc"),)
    assert sc.base_of("plain") == "qp-mpc" and sc.base_of("qp-mpc") == "qp-mpc"
    own, base = sc.settings_of("plain"), sc.settings_of("qp-mpc")
    assert type(own) is type(base)
    assert own.horizon == 7 and own.fault_accommodation == "none"
    assert base.fault_accommodation == "estimate"


def test_a_base_spelled_by_its_section_key_is_the_registered_controller():
    sc = load_scenario_text(_doc("""\
        run: [short]
        short: {base: qp_mpc, horizon: 3}
        """))
    assert sc.base_of("short") == "qp-mpc" and sc.settings_of("short").horizon == 3


@pytest.mark.parametrize(("controllers", "key", "words"), [
    ("run: [v]\nv: {base: qp-mcp}\n", "controllers.v.base", "did you mean 'qp-mpc'"),
    ("run: [v]\nv: {base: qp-mpc, horizn: 4}\n", "controllers.v.horizn",
     "did you mean 'horizon'"),
    ("run: [qp-mpc]\nqp-mpc: {base: hftpc}\n", "controllers.qp-mpc", "registered controller"),
    ("run: [w]\nv: {base: qp-mpc}\nw: {base: v, horizon: 3}\n", "controllers.w.base",
     "itself a variant"),
    ("run: [v]\nv: {base: qp-mpc, horizon: 0}\n", "controllers.v.horizon", "greater than"),
    ("run: [v]\nv: {base: qp-mpc, fault_accommodation: off}\n",
     "controllers.v.fault_accommodation", "estimate"),
    ("run: [v]\nv: {base: [qp-mpc]}\n", "controllers.v.base", "registered controller"),
    ("run: [a/b]\na/b: {base: qp-mpc}\n", "controllers.a/b", "label"),
    ("run: [plian]\nplain: {base: qp-mpc}\n", "controllers.run[0]", "did you mean 'plain'"),
])
def test_bad_variant_definitions_name_file_key_and_line(controllers, key, words):
    e = _err(_doc(controllers))
    assert e.file == "bad.yaml" and e.key == key and e.line is not None, (e.key, str(e))
    assert words in str(e)


def test_bad_variant_exits_2_on_the_command_line(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(_doc("run: [v]\nv: {base: nope}\n"), encoding="utf-8")
    res = CliRunner().invoke(app, ["validate", str(f)])
    assert res.exit_code == 2, res.output
    assert "controllers.v.base" in res.output and "line" in res.output
    assert "Traceback" not in res.output


def test_an_unknown_section_without_base_mentions_variants():
    e = _err(_doc("run: [qp-mpc]\nplain: {fault_accommodation: none}\n"))
    assert e.key == "controllers.plain" and "base:" in str(e)


def test_the_shipped_ablation_scenario_defines_its_four_controllers():
    sc = load_scenario(SCENARIOS / "hybrid_arm_ablation.yaml")
    assert sc.controllers == ("hftpc", "qp-mpc", "qp-mpc-plain", "hftpc-no-comp")
    assert dict(sc.variants) == {"qp-mpc-plain": "qp-mpc", "hftpc-no-comp": "hftpc"}
    for label in ("qp-mpc-plain", "hftpc-no-comp"):
        own, base = sc.settings_of(label), sc.settings_of(sc.base_of(label))
        assert own.fault_accommodation == "none"
        assert own.model_dump(exclude={"fault_accommodation"}) == base.model_dump(
            exclude={"fault_accommodation"})


def test_a_controller_may_have_an_observer_of_its_own():
    sc = load_scenario_text(_doc("""\
        run: [qp-mpc, state]
        state: {base: qp-mpc, fault_accommodation: none, observer: {estimate: none,
                process_cov_state: 1.0e-3}}
        """))
    assert sc.observer_of("qp-mpc") == sc.observer and sc.observer.estimate == "actuator"
    own = sc.observer_of("state")
    assert own.estimate == "none" and own.process_cov_state == 1e-3
    assert own.design == sc.observer.design and own.measurement_cov == sc.observer.measurement_cov


@pytest.mark.parametrize(("controllers", "key", "words"), [
    ("run: [v]\nv: {base: qp-mpc, observer: {estimat: none}}\n", "controllers.v.observer.estimat",
     "unknown observer key"),
    ("run: [qp-mpc]\nqp_mpc: {observer: {process_cov_state: -1}}\n",
     "controllers.qp_mpc.observer.process_cov_state", "greater than"),
    ("run: [v]\nv: {base: qp-mpc, observer: {design: poles, poles: [0.5]}}\n",
     "controllers.v.observer.poles", "needs 3 poles"),
])
def test_a_bad_controller_observer_names_its_key(controllers, key, words):
    e = _err(_doc(controllers))
    assert e.key == key and e.line is not None and words in str(e), (e.key, str(e))
