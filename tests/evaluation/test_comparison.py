"""The pair a run compares: named by the scenario (`controllers.compare`) or `--compare`,
else hftpc / qp-mpc when both run; the names checked at the YAML edge (file, key, line)."""

from __future__ import annotations

import pytest

from hftpc_bench.errors import InputError, ScenarioError, UnknownNameError
from hftpc_bench.evaluation.comparison import (
    DEFAULT,
    Comparison,
    comparison_of,
    ident,
    parse_compare,
    sentence_pair,
)
from hftpc_bench.spec.scenario import load_scenario_text, override_settings
from tests.spec.test_scenario import MINIMAL


def test_the_named_pair_when_both_run_else_the_default_else_none() -> None:
    names = ["qp-mpc", "tube", "hftpc"]
    assert comparison_of(names, ["tube", "qp-mpc"]) == Comparison("tube", "qp-mpc")
    assert comparison_of(names, ("qp-mpc", "tube")).names == ("qp-mpc", "tube")
    assert comparison_of(names) == DEFAULT and DEFAULT.is_default
    assert comparison_of(names, ["lqr", "qp-mpc"]) == DEFAULT  # lqr did not run
    assert comparison_of(["tube", "qp-mpc"]) is None  # no ratio without a pair
    assert sentence_pair(["tube", "lqr", "x"]) == Comparison("tube", "lqr")  # the first two
    assert sentence_pair(["tube"]) is None


def test_keys_name_the_pair_and_the_default_keys_are_unchanged() -> None:
    assert DEFAULT.key("step_time") == "step_time_hftpc_over_qp_mpc"
    assert DEFAULT.key("step_time_sgm_ratio") == "step_time_sgm_ratio_hftpc_over_qp_mpc"
    assert Comparison("tube-mpc", "qp-mpc-plain").key("x") == "x_tube_mpc_over_qp_mpc_plain"
    assert ident("a--b c") == "a_b_c" and Comparison("a", "b").label == "a / b"


@pytest.mark.parametrize("text", ["hftpc", "hftpc,", "a,b,c", "hftpc,hftpc"])
def test_compare_takes_two_different_names(text) -> None:
    with pytest.raises(ValueError, match="--compare"):
        parse_compare(text)


COMPARE = MINIMAL + """\
controllers:
  run: [qp-mpc, hftpc, plain]
  plain: {base: qp-mpc, fault_accommodation: none}
  compare: {subject: SUBJECT, reference: REFERENCE}
"""


def _load(subject: str, reference: str):
    return load_scenario_text(COMPARE.replace("SUBJECT", subject)
                              .replace("REFERENCE", reference), "c.yaml")


def test_the_scenario_names_any_pair_of_its_controllers_variants_too() -> None:
    assert _load("plain", "hftpc").compare == ("plain", "hftpc")
    assert load_scenario_text(MINIMAL).compare is None


@pytest.mark.parametrize(("subject", "reference", "key", "line", "words"), [
    ("hftcp", "qp-mpc", "controllers.compare.subject", 15,
     "unknown controller 'hftcp' (did you mean 'hftpc'?)"),
    ("hftpc", "robust-qp-mpc", "controllers.compare.reference", 15,
     "the reference 'robust-qp-mpc' of the comparison is not run"),
    ("hftpc", "hftpc", "controllers.compare", 15, "both 'hftpc'"),
])
def test_a_bad_pair_names_file_key_and_line(subject, reference, key, line, words) -> None:
    with pytest.raises(ScenarioError) as err:
        _load(subject, reference)
    e = err.value
    assert (e.file, e.key, e.line) == ("c.yaml", key, line) and words in str(e), str(e)


def test_an_unknown_key_of_compare_is_refused() -> None:
    with pytest.raises(InputError, match="subjet"):
        load_scenario_text(MINIMAL + "controllers:\n  compare: {subjet: hftpc, "
                                     "reference: qp-mpc}\n")


def test_the_command_line_pair_overrides_and_is_checked() -> None:
    sc = _load("hftpc", "qp-mpc")
    assert override_settings(sc, compare="plain,qp-mpc").compare == ("plain", "qp-mpc")
    assert override_settings(sc, compare="qp-mpc,hftpc", controllers=["qp-mpc", "hftpc"]
                             ).compare == ("qp-mpc", "hftpc")
    with pytest.raises(InputError, match="'plain' is not run") as err:
        override_settings(sc, compare="plain,hftpc", controllers=["qp-mpc", "hftpc"])
    assert err.value.key == "--compare"
    with pytest.raises(UnknownNameError, match="did you mean 'qp-mpc'"):
        override_settings(sc, compare="hftpc,qp-mcp")
    with pytest.raises(InputError, match="two controller names"):
        override_settings(sc, compare="hftpc")
