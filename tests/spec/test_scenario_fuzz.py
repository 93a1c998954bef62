"""Property-based tests of scenario validation: any document validates or raises InputError.

Random documents, random text and random mutations of the shipped scenarios (deleted keys,
wrong types, unknown keys, nan/inf/negative/huge numbers, reshaped matrices, lists swapped
for scalars, deep random values) go through `load_scenario_text`; a sample of them also
through `hftpc-bench validate`, which must exit 0 or 2 and never print a traceback.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.spec.scenario import load_scenario_text
from tests.conftest import SCENARIOS

SHIPPED = sorted(p for p in SCENARIOS.rglob("*.yaml") if p.name != "set.yaml")
SHIPPED_DATA = {p.name: yaml.safe_load(p.read_text(encoding="utf-8")) for p in SHIPPED}
# keys the schema knows, so random documents reach past the first "unknown key"
KEYS = ["name", "Ts", "steps", "seed", "model", "modes", "A", "B", "C", "Ad", "E", "c",
        "weights", "Q0", "R0", "bounds", "u_min", "u_max", "y_min", "y_max", "delay", "min",
        "max", "faults", "plant", "kind", "x_max", "reference", "value", "initial", "x0",
        "noise", "observer", "controllers", "run", "switching", "tracked", "time"]
FUZZ = settings(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# ------------------------------------------------------------------ value strategies

numbers = st.one_of(
    st.integers(-10, 10), st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e300, -1e300, 1e-300, math.nan, math.inf, -math.inf]))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8),
                    st.sampled_from(["hftpc", "qp-mpc", "linear", "actuator", "loe", "1e-3"]))
yaml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)),
                                            inner, max_size=4)),
    max_leaves=25)
matrices = st.one_of(
    numbers,
    st.lists(numbers, max_size=4),
    st.integers(0, 4).flatmap(lambda c: st.lists(st.lists(numbers, min_size=c, max_size=c),
                                                 max_size=4)),
    st.lists(st.lists(numbers, max_size=4), max_size=4))  # ragged


# ------------------------------------------------------------------ mutations


def _paths(node: Any, path: tuple = ()) -> list[tuple]:
    """Every key path in a parsed document (mappings and lists)."""
    out = [path]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, path + (i,))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for part in path:
        doc = doc[part]
    return doc


def _reshape(value: Any, how: int) -> Any:
    """A matrix with a row or a column dropped or added, transposed, or flattened."""
    if not isinstance(value, list) or not value:
        return [[value, value]] if how % 2 else [value, value, value]
    rows = [r if isinstance(r, list) else [r] for r in value]
    if how == 0:
        return rows[:-1]
    if how == 1:
        return [r[:-1] for r in rows]
    if how == 2:
        return rows + [rows[-1]]
    if how == 3:
        return [list(c) for c in zip(*rows, strict=False)]
    return [x for r in rows for x in r]


def _mutate(doc: Any, path: tuple, op: int, payload: Any, r: int) -> Any:
    """Apply one mutation at `path`; returns the new document (may replace the root)."""
    if not path:
        return payload if op == 0 else doc
    parent, key = _get(doc, path[:-1]), path[-1]
    old = parent[key]
    if op == 0:  # delete
        del parent[key]
    elif op == 1:  # a value of another type
        parent[key] = payload
    elif op == 2 and isinstance(old, dict):  # an unknown key next to the known ones
        old[f"unknown_{r % 97}"] = payload
    elif op == 3:  # a number replaced by nan/inf/negative/huge
        parent[key] = {0: math.nan, 1: math.inf, 2: -math.inf, 3: 1e300, 4: -1.0, 5: 0,
                       6: -(abs(old) if isinstance(old, (int, float)) else 1) * 7}[(r // 13) % 7]
    elif op == 4:  # a matrix of another shape
        parent[key] = _reshape(old, (r // 13) % 5)
    elif op == 5:  # lists swapped for scalars and back
        parent[key] = old[0] if isinstance(old, list) and old else [old]
    else:  # a deep random value
        parent[key] = payload
    return doc


mutation = st.tuples(st.integers(0, 6), st.one_of(yaml_values, matrices), st.integers(0, 10**6))


def _check(text: str) -> str:
    """Validation either succeeds or raises InputError with a message naming the file."""
    try:
        load_scenario_text(text, file="fuzz.yaml")
    except InputError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.yaml"), msg
        assert "Traceback" not in msg and "\n" not in msg.strip(), msg
        return "invalid"
    return "ok"


def _dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


# ------------------------------------------------------------------ the properties


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(sorted(SHIPPED_DATA)), st.lists(mutation, min_size=1, max_size=3))
def test_mutated_shipped_scenarios_validate_or_raise_input_error(name, mutations):
    doc = copy.deepcopy(SHIPPED_DATA[name])
    for op, payload, pick in mutations:
        paths = _paths(doc)
        doc = _mutate(doc, paths[pick % len(paths)], op, payload, pick)
    _check(_dump(doc))


@pytest.mark.slow
@FUZZ
@given(st.dictionaries(st.sampled_from(KEYS), yaml_values, max_size=8))
def test_random_documents_validate_or_raise_input_error(doc):
    _check(_dump(doc))


@FUZZ
@given(st.text(alphabet=st.sampled_from(list("ab:-[]{},.&*!|>'\"#%@ \n\t\x00\x07é1")),
               max_size=60))
def test_random_text_raises_input_error(text):
    assert _check(text) == "invalid"


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(sorted(SHIPPED_DATA)), st.lists(matrices, min_size=1, max_size=4),
       st.integers(0, 10**6))
def test_matrices_of_any_shape_and_value(name, values, pick):
    doc = copy.deepcopy(SHIPPED_DATA[name])
    mats = [p for p in _paths(doc) if p and p[-1] in ("A", "B", "C", "Ad", "E", "Q0", "R0",
                                                      "u_max", "x0", "loe_max")]
    for i, value in enumerate(values):
        path = mats[(pick + i) % len(mats)]
        _get(doc, path[:-1])[path[-1]] = value
    _check(_dump(doc))


@settings(FUZZ, max_examples=25)
@given(st.sampled_from(sorted(SHIPPED_DATA)), st.lists(mutation, min_size=1, max_size=2),
       st.sampled_from([0, 1]))
@pytest.mark.slow
def test_cli_validate_exits_0_or_2_without_traceback(tmp_path_factory, name, mutations,
                                                      raw_bytes):
    doc = copy.deepcopy(SHIPPED_DATA[name])
    for op, payload, pick in mutations:
        paths = _paths(doc)
        doc = _mutate(doc, paths[pick % len(paths)], op, payload, pick)
    path: Path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    data = _dump(doc).encode("utf-8")
    path.write_bytes(data if not raw_bytes else data[: len(data) // 2] + b"\xff\xfe")
    res = CliRunner().invoke(app, ["validate", "--no-design", str(path)])
    assert res.exit_code in (0, 2), (res.output, res.exception)
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    if res.exit_code == 2:
        assert str(path) in res.output
