"""Issue 27: inputs that were accepted silently or named the wrong key, and long values
echoed whole into a message: each is refused naming its own key, briefly."""

from __future__ import annotations

import pytest

from benchmarks import hostile
from hftpc_bench.errors import InputError
from hftpc_bench.spec.scenario import load_scenario_text


@pytest.mark.parametrize("text, key, fragment", [
    (hostile.tiny().replace("Ts: 0.1", "Ts: 5.0e-324"), "Ts", "at least 1e-09"),
    (hostile.tiny("reference: {kind: sine, amplitude: 1.0, frequency: 5.0}\n"),
     "reference.frequency", "Nyquist"),
    (hostile.tiny("reference: {kind: step, value: 1.0, time: -5}\n"), "reference.time",
     "before the run starts"),
    (hostile.tiny("observer: {measurement_cov: 1.0e300}\n"), "observer.measurement_cov",
     "beyond 1e+12"),
    (hostile.tiny().replace("{u_max: [5.0]}", "{u_max: [-1.0e400]}"), "model.bounds.u_max",
     "admits no value"),
    (hostile.tiny("noise: {measurement_std: -1}\n"), "noise.measurement_std", ">= 0"),
    (hostile.tiny("labels: &l {}\nmetrics:\n  <<: *l\n"), "metrics.<<", "merge keys"),
    (hostile.tiny(name="\U0001F600" * 100), "name", "400 bytes"),
])
def test_refused_naming_the_key(text, key, fragment):
    with pytest.raises(InputError) as info:
        load_scenario_text(text)
    assert info.value.key == key and fragment in str(info.value)


def test_a_long_value_is_not_echoed_whole():
    with pytest.raises(InputError) as info:
        load_scenario_text(hostile.tiny("description: " + "x" * 200_000 + "\n"))
    assert len(str(info.value)) < 500 and "200002 characters" in str(info.value)


def test_a_sine_below_nyquist_still_runs():
    load_scenario_text(hostile.tiny("reference: {kind: sine, amplitude: 1.0, frequency: 4.9}\n"))


def test_a_list_of_200000_values_is_refused_before_parsing():
    from hftpc_bench.spec.yaml_source import SourceDoc

    text = "values: [" + ", ".join("1" for _ in range(200_000)) + "]\n"
    with pytest.raises(InputError, match="more than 100000 values"):
        SourceDoc(text, "sw.yaml")
