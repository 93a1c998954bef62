"""What the command prints: --version, list, run's table / --json / --quiet, progress lines
when piped, help without type tags on flags."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from hftpc_bench import __version__
from hftpc_bench.cli import app


@pytest.mark.slow
def test_version_and_module_entry_point():
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"hftpc-bench {__version__}"
    done = subprocess.run([sys.executable, "-m", "hftpc_bench", "--help"], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0 and "Usage:" in done.stdout and "run" in done.stdout


def test_list_shows_shipped_scenarios_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the checkout
    res = CliRunner().invoke(app, ["list"])
    assert res.exit_code == 0
    assert "hybrid_arm " in res.output and "kothare1996_angular" in res.output


@pytest.mark.slow
def test_help_shows_no_python_types_and_ends_with_examples_and_exit_codes():
    res = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "120"})
    assert res.exit_code == 0 and "--json" in res.output
    assert "<" not in res.output.replace("<name>-<time>", "")  # no <bool>, <list[str]>
    assert "{scenario}" not in res.output and "run [OPTIONS] SCENARIO" in res.output
    assert re.search(r"--steps\s+INTEGER", res.output)  # a value still says what it is
    assert re.search(r"--plugin\s+PATH", res.output)
    assert "Examples:" in res.output and "hftpc-bench run hybrid_arm" in res.output
    assert "Exit codes: 0 ok" in res.output


@pytest.mark.parametrize("command", ["report", "compare"])
def test_every_argument_and_option_has_help(command):
    import typer.main

    cmd = typer.main.get_command(app).commands[command]
    params = [p for p in cmd.params if p.name != "help"]
    assert params
    for p in params:
        assert getattr(p, "help", None), f"{command} {p.name} has no help"


@pytest.mark.slow
def test_run_json_is_the_only_stdout_and_files_are_readable(tmp_path):
    out = tmp_path / "run"
    old = os.umask(0o022)
    try:
        done = subprocess.run([sys.executable, "-m", "hftpc_bench", "run", "hybrid_arm",
                               "--steps", "20", "--out", str(out), "--json"],
                              capture_output=True, text=True, timeout=300,
                              env={**os.environ, "MPLBACKEND": "Agg"})
    finally:
        os.umask(old)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # nothing but the document on stdout
    assert doc["run_dir"] == str(out) and doc["status"] == "complete"
    rows = {r["row"]: r["values"] for r in doc["table"]}
    assert set(rows["Convergence time (s)"]) == {"hftpc", "qp-mpc"}
    assert doc["summary"]["controllers"]["hftpc"]["steps_run"] == 20
    assert "hftpc: 20/20 steps" in done.stderr  # piped: a progress line per controller
    files = [p for p in out.rglob("*") if p.is_file()]
    assert files and {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o644}


@pytest.mark.slow
def test_run_prints_a_table_not_the_definitions(tmp_path):
    res = CliRunner().invoke(app, ["run", "kothare1996_angular", "--steps", "10", "--out",
                                   str(tmp_path / "a"), "--no-plots"])
    assert res.exit_code == 0, res.output
    assert "Convergence time (s)" in res.stdout and "run directory:" in res.stdout
    # the table (with its CPU-time and load rows) and two lines, not the definitions' pages
    assert "Metric definitions" not in res.stdout and len(res.stdout.splitlines()) < 60
    quiet = CliRunner().invoke(app, ["run", "kothare1996_angular", "--steps", "10", "--out",
                                     str(tmp_path / "b"), "--no-plots", "--quiet"])
    assert quiet.exit_code == 0 and quiet.stdout.strip() == f"run directory: {tmp_path / 'b'}"
