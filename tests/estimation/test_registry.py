"""The estimator registry: the shipped designs, an unknown design named at its key and line,
and a second real estimator, docs/extending.md's Luenberger observer, registered from its
one file and run in closed loops."""

from __future__ import annotations

import re
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import DimensionError, InputError
from hftpc_bench.estimation import registry
from hftpc_bench.estimation.measured import MeasuredState
from hftpc_bench.estimation.observer import AugmentedFaultObserver
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.plugins import PLUGINS_ENV, load_plugins
from hftpc_bench.spec.scenario import load_scenario_text
from tests.conftest import ROOT

# a lightly damped plant measured in its position only; the estimate starts at 0, the
# state at [0.5, 0]
DOC = textwrap.dedent("""\
    name: estimated
    Ts: 0.1
    steps: 40
    model:
      modes:
        - A: [[1.0, 0.1], [-0.2, 0.95]]
          B: [[0.0], [0.1]]
          C: [[1.0, 0.0]]
      weights: {Q0: [[1.0, 0.0], [0.0, 0.1]], R0: 0.1}
      bounds: {u_min: [-5.0], u_max: [5.0]}
    initial: {x0: [0.5, 0.0]}
    reference: {kind: step, value: 0.0, time: 1.0, final: 0.3}
    OBSERVER
    controllers:
      run: [qp-mpc]
      qp-mpc: {horizon: 5}
    """)

LUENBERGER = "observer: {design: luenberger, estimate: none, poles: [0.4, 0.5]}"


def _doc(observer: str) -> str:
    return DOC.replace("OBSERVER", observer)


@pytest.fixture(scope="module")
def luenberger(tmp_path_factory):
    """docs/extending.md's estimator block as a plugin file, loaded into this process; the
    registry as it was afterwards."""
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- extending-example: estimator -->\s*```python\n(.*?)```", text,
                      re.S)
    assert block, "no estimator example in docs/extending.md"
    path = tmp_path_factory.mktemp("plugins") / "luenberger.py"
    path.write_text(block.group(1), encoding="utf-8")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(registry, "_entries", dict(registry.entries()))
        mp.setenv(PLUGINS_ENV, str(path))
        load_plugins()
        yield path


def test_the_shipped_designs_are_registered_under_their_names():
    sc = load_scenario_text(_doc("observer: {estimate: none}"))
    assert {"kalman", "poles", "lmi", "measured_state"} <= set(registry.estimator_names())
    assert isinstance(registry.make_estimator(sc.model, sc.observer, sc.x0_hat),
                      AugmentedFaultObserver)
    full = load_scenario_text(_doc("observer: {design: measured_state, estimate: none}")
                              .replace("C: [[1.0, 0.0]]", "C: [[1.0, 0.0], [0.0, 1.0]]"))
    assert isinstance(registry.make_estimator(full.model, full.observer, full.x0_hat),
                      MeasuredState)


@pytest.mark.parametrize(("observer", "key"), [
    ("observer: {design: kalmn}", "observer.design"),
    ("controllers:\n  qp-mpc: {observer: {design: kalmn}}", "controllers.qp-mpc.observer.design"),
])
def test_an_unknown_design_is_named_at_its_key_and_line(observer, key):
    text = _doc("").replace("controllers:\n  run: [qp-mpc]\n  qp-mpc: {horizon: 5}\n", "")
    text += observer + "\n"
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="bad.yaml")
    e = info.value
    assert e.file == "bad.yaml" and e.key == key
    assert e.line == text.splitlines().index(observer.splitlines()[-1]) + 1
    assert "unknown observer design 'kalmn' (did you mean 'kalman'?)" in str(e)
    assert "measured_state" in str(e)  # the known names


def test_an_unknown_design_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(_doc("observer: {design: luenbergr, estimate: none}"))
    res = CliRunner().invoke(app, ["validate", "--no-design", str(bad)])
    assert res.exit_code == 2, res.output
    assert f"{bad}:13" in res.output and "key 'observer.design'" in res.output
    assert "unknown observer design 'luenbergr'" in res.output and "--plugin" in res.output
    assert "Traceback" not in res.output


def test_a_plugin_design_is_suggested_and_its_own_checks_run(luenberger):
    with pytest.raises(InputError, match=r"did you mean 'luenberger'\?"):
        load_scenario_text(_doc("observer: {design: luenbergr, estimate: none}"))
    text = _doc("observer: {design: luenberger, estimate: none, poles: [0.4, 0.5, 0.6]}")
    with pytest.raises(DimensionError, match="luenberger needs 2 poles, found 3") as info:
        load_scenario_text(text, file="s.yaml")
    assert info.value.key == "observer.poles" and info.value.line == 13
    with pytest.raises(InputError, match="estimates no faults") as info:
        load_scenario_text(_doc("observer: {design: luenberger}"))
    assert info.value.key == "observer.estimate"


def test_the_documented_estimator_runs_a_closed_loop(luenberger):
    """Noise-free and with the model as the plant, the estimation error of a Luenberger
    observer in filter form obeys e(k|k) = (I - L C) A e(k-1|k-1) exactly, with the
    eigenvalues placed at 0.4 and 0.5."""
    sc = load_scenario_text(_doc(LUENBERGER))
    run = simulate_controller(sc, "qp-mpc")
    assert run.status == "ok" and run.steps_run == 40
    md = sc.model.modes[0]
    est = registry.make_estimator(sc.model, sc.observer, sc.x0_hat)
    M = (np.eye(2) - est.gains[0] @ md.C) @ md.A
    np.testing.assert_allclose(sorted(np.linalg.eigvals(M).real), [0.4, 0.5], atol=1e-9)
    err = run.log.x - run.log.x_hat
    for k in range(1, 40):
        np.testing.assert_allclose(err[k], M @ err[k - 1], atol=1e-12, rtol=0)
    assert np.linalg.norm(err[20]) < 1e-4 * np.linalg.norm(err[0])
    assert not run.log.fa_hat.any() and not run.log.fault_detected.any()
    assert abs(run.log.y_true[-1, 0] - 0.3) < 0.02  # and the loop tracks the new set point
    # the design is what ran: the scenario's Kalman filter estimates otherwise
    kalman = simulate_controller(load_scenario_text(_doc("observer: {estimate: none}")), "qp-mpc")
    assert np.abs(kalman.log.x_hat[1:5] - run.log.x_hat[1:5]).max() > 1e-3


def test_a_controller_runs_its_own_plugin_estimator_through_the_cli(tmp_path, luenberger,
                                                                    monkeypatch):
    """`controllers.<name>.observer.design` names the plugin's estimator for that loop only."""
    monkeypatch.setenv(PLUGINS_ENV, str(luenberger))
    text = _doc("observer: {estimate: none}").replace(
        "qp-mpc: {horizon: 5}",
        "qp-mpc: {horizon: 5}\n  own: {base: qp-mpc, observer: {design: luenberger}}").replace(
        "run: [qp-mpc]", "run: [qp-mpc, own]")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    res = CliRunner().invoke(app, ["run", str(path), "--plugin", str(luenberger), "--no-plots",
                                   "--quiet", "--out", str(tmp_path / "run")])
    assert res.exit_code == 0, res.output
    import pandas as pd

    df = pd.read_parquet(tmp_path / "run" / "steps.parquet")
    own, base = df[df.controller == "own"], df[df.controller == "qp-mpc"]
    assert len(own) == len(base) == 40
    sc = load_scenario_text(text)
    assert sc.observer_of("own").design == "luenberger"
    assert sc.observer_of("qp-mpc").design == "kalman"
    err = (own[["x_0", "x_1"]].to_numpy() - own[["xhat_0", "xhat_1"]].to_numpy())
    assert np.linalg.norm(err[20]) < 1e-2 * np.linalg.norm(err[0])
    assert not np.allclose(own["xhat_1"].to_numpy()[1:5], base["xhat_1"].to_numpy()[1:5])
