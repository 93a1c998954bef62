"""docs/extending.md: its example controller and plant, run through `hftpc-bench run` in a
fresh process with --plugin, and the input errors a plugin's user sees (exit 2)."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

DOC = ROOT / "docs" / "extending.md"

SCENARIO = """\
name: lqr_demo
Ts: 0.1
steps: 40
model:
  modes:
    - {A: [[1.0, 0.1], [0.0, 1.0]], B: [[0.005], [0.1]], C: [[1.0, 0.0]]}
  weights: {Q0: [1.0, 0.1], R0: 0.1}
  bounds: {u_max: 5.0}
PLANT
reference: {kind: step, value: 0.0, time: 1.0, final: 1.0}
controllers:
  run: RUN
  lqr: SETTINGS
"""


def example(which: str) -> str:
    """The python block after the `<!-- extending-example: which -->` marker."""
    text = DOC.read_text(encoding="utf-8")
    found = re.search(rf"<!-- extending-example: {which} -->\s*```python\n(.*?)```", text,
                      re.S)
    assert found, f"no {which} example in {DOC}"
    return found.group(1)


@pytest.fixture(scope="module")
def plugins(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("plugins")
    out = {}
    for which in ("controller", "plant"):
        out[which] = base / f"example_{which}.py"
        out[which].write_text(example(which), encoding="utf-8")
    return out


def scenario(tmp_path: Path, *, run: str = "[lqr, qp-mpc]", settings: str = "{input_weight: 2.0}",
             plant: str = "") -> Path:
    text = (SCENARIO.replace("PLANT\n", plant + "\n" if plant else "")
            .replace("RUN", run).replace("SETTINGS", settings))
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "HFTPC_BENCH_CACHE": str(tmp_path / "cache")}
    env.pop("HFTPC_BENCH_PLUGINS", None)
    return subprocess.run([sys.executable, "-m", "hftpc_bench", *map(str, args)], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_the_documented_controller_runs_through_the_cli(tmp_path, plugins) -> None:
    res = cli(tmp_path, "run", scenario(tmp_path), "--plugin", plugins["controller"],
              "--no-plots", "--out", tmp_path / "run", "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)["summary"]["controllers"]
    lqr = summary["lqr"]
    assert lqr["steps_run"] == 40 and lqr["failed_steps"] == 0
    assert math.isfinite(lqr["metrics"]["iae"]) and lqr["metrics"]["iae"] > 0
    assert summary["qp-mpc"]["steps_run"] == 40
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    # its own setting, and the ones every controller inherits (controllers/settings.py)
    assert manifest["settings"]["lqr"] == {"input_weight": 2.0,
                                           "fault_accommodation": "estimate", "observer": None}
    assert manifest["solvers_used"] == {"lqr": "none", "qp-mpc": "daqp"}  # from info()


@pytest.mark.slow
def test_the_documented_plant_runs_through_the_cli(tmp_path, plugins) -> None:
    path = scenario(tmp_path, run="[lqr]", settings="{}",
                    plant="plant: {kind: drag_cart, parameters: {drag: 0.2}}")
    res = cli(tmp_path, "run", path, "--plugin", plugins["controller"], "--plugin",
              plugins["plant"], "--no-plots", "--out", tmp_path / "run", "--json")
    assert res.returncode == 0, res.stderr
    lqr = json.loads(res.stdout)["summary"]["controllers"]["lqr"]
    assert lqr["steps_run"] == 40 and math.isfinite(lqr["metrics"]["iae"])


@pytest.mark.slow
@pytest.mark.parametrize(("run", "settings", "line", "key", "words"), [
    ("[lqx, qp-mpc]", "{input_weight: 2.0}", 11, "controllers.run[0]",
     "unknown controller 'lqx' (did you mean 'lqr'?)"),
    ("[lqr]", "{input_weigth: 2.0}", 12, "controllers.lqr.input_weigth",
     "unknown key 'input_weigth' (did you mean 'input_weight'?)"),
    ("[lqr]", "{input_weight: -1}", 12, "controllers.lqr.input_weight",
     "greater than 0"),
])
def test_bad_names_and_settings_exit_2_with_file_key_and_line(tmp_path, plugins, run, settings,
                                                              line, key, words) -> None:
    path = scenario(tmp_path, run=run, settings=settings)
    res = cli(tmp_path, "run", path, "--plugin", plugins["controller"], "--no-plots")
    assert res.returncode == 2, res.stderr
    assert f"s.yaml:{line}, key '{key}'" in res.stderr and words in res.stderr, res.stderr


@pytest.mark.slow
@pytest.mark.parametrize(("body", "words"), [
    ("x = 1\n", "registers no controller, plant, estimator, metric or"),
    ("raise RuntimeError('boom')\n", "the plugin failed to import: RuntimeError: boom"),
    ("from hftpc_bench.controllers.registry import register\n"
     "from hftpc_bench.controllers.settings import ControllerSettings\n"
     "register('qp-mpc', settings=ControllerSettings)(lambda sc: None)\n",
     "controller 'qp-mpc' is registered already; pass replace=True"),
])
def test_a_broken_plugin_exits_2_naming_the_file(tmp_path, body, words) -> None:
    plugin = tmp_path / "broken.py"
    plugin.write_text(body, encoding="utf-8")
    res = cli(tmp_path, "run", scenario(tmp_path), "--plugin", plugin, "--no-plots")
    assert res.returncode == 2, res.stderr
    assert "broken.py" in res.stderr and words in res.stderr, res.stderr
    missing = cli(tmp_path, "run", scenario(tmp_path), "--plugin", tmp_path / "none.py")
    assert missing.returncode == 2 and "plugin file not found" in missing.stderr


@pytest.mark.slow
def test_a_plugin_controller_without_its_plugin_says_how_to_load_it(tmp_path) -> None:
    res = cli(tmp_path, "validate", scenario(tmp_path))
    assert res.returncode == 2
    assert "key 'controllers.lqr': unknown controller 'lqr'" in res.stderr + res.stdout
    assert "needs --plugin FILE.py" in res.stderr + res.stdout
