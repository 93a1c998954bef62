"""The Python API: results without writing anything, the same numbers as a written run, and
the README's example as written there."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from hftpc_bench import api
from hftpc_bench.errors import InputError

from .conftest import ROOT

pytestmark = pytest.mark.slow


def test_run_without_writing_gives_frames_and_typed_summary(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = api.run(api.load("kothare1996_angular"), steps=15)
    assert list(tmp_path.iterdir()) == []  # nothing written, not even results/
    assert res.run_dir is None and res.status == "complete"
    assert isinstance(res.steps, pd.DataFrame) and len(res.steps) == 15 * len(res.controllers)
    h = res.controllers["hftpc"]
    assert isinstance(h, api.ControllerReport)  # not evaluation.summary's ControllerSummary
    assert not hasattr(api, "ControllerSummary")
    assert h.steps_run == 15 and h.step_ms.n == 14  # the warm-up step is left out
    assert h.step_ms.median == pytest.approx(
        res.steps.query("controller == 'hftpc' and not warmup")["step_ms"].median())
    rows = dict(res.table)
    assert set(rows["Run status (steps run / total)"]) == set(res.controllers)
    # success means what it means in suite and sweep (evaluation/success.py)
    from hftpc_bench.evaluation.success import failure_reasons

    for name, c in res.controllers.items():
        why = failure_reasons(res.summary["controllers"][name])
        assert c.failure_reasons == tuple(why) and c.success is (not why)
    assert res.table_markdown().startswith("# Comparison: kothare1996_angular")


def test_written_run_matches_the_unwritten_one(tmp_path):
    sc = api.load("kothare1996_angular")
    a = api.run(sc, ["qp-mpc"], steps=12)
    b = api.run(sc, ["qp-mpc"], steps=12, out=tmp_path / "run", plots=False)
    assert b.run_dir == tmp_path / "run" and (b.run_dir / "summary.json").is_file()
    cols = ["u_0", "y_0", "ytrue_0", "x_0", "x_1"]
    pd.testing.assert_frame_equal(a.steps[cols], b.steps[cols])
    assert a.controllers["qp-mpc"].metrics["iae"] == b.controllers["qp-mpc"].metrics["iae"]


def test_bad_names_are_input_errors():
    with pytest.raises(InputError, match="unknown controller"):
        api.run("kothare1996_angular", ["lqr"], steps=3)
    with pytest.raises(InputError, match="did you mean"):
        api.load("hybrid_armm")


def test_the_pair_compared_is_an_argument():
    sc = api.load("kothare1996_angular")
    res = api.run(sc, steps=6, compare=("qp-mpc", "hftpc"))  # the default pair reversed
    assert res.summary["meta"]["compare"] == ["qp-mpc", "hftpc"]
    assert "step_time_qp_mpc_over_hftpc" in res.summary["ratios"]
    assert "Per-step time ratio qp-mpc / hftpc (solver steps)" in dict(res.table)
    with pytest.raises(InputError, match="'hftpc' is not run") as err:
        api.run(sc, ["qp-mpc"], steps=3, compare="hftpc,qp-mpc")
    assert err.value.key == "compare"


def test_the_readme_example_runs(tmp_path, monkeypatch, capsys):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- api-example -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README.md lost its API example"
    monkeypatch.chdir(tmp_path)
    exec(compile(block.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "hftpc" in out and "qp-mpc" in out
    assert not any(Path(tmp_path).iterdir())
