"""table.md shape and determinism, the self-contained report.html, and rebuild."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.evaluation.metrics import json_safe, summarize_controller
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.reporting import plots, report

Ts = 0.01
ONSET = 0.5

DISSERTATION = {
    "Chattering interval of position (rad)": {"MPC approach": "−0.1 ~ 1.8", "HFTPC": "0 ~ 0.6"},
    "Convergence time (s)": {"MPC approach": "0.8", "HFTPC": "0.2"},
    "Chattering interval, faulty case (rad)": {"MPC approach": "−0.9 ~ 1.8", "HFTPC": "0 ~ 0.6"},
    "Convergence time, faulty case (s)": {"MPC approach": "0.7 ~ 1.0", "HFTPC": "0.2"},
    "Error dynamics (rad)": {"MPC approach": "−1.5 ~ 0.6", "HFTPC": "−0.2 ~ 0.35"},
}


def _steps(name: str, tau: float, step_ms: float, n: int = 101) -> pd.DataFrame:
    k = np.arange(n)
    t = k * Ts
    y = np.where(t < ONSET - 1e-9, 1 - np.exp(-t / tau), 1 - 0.5 * np.exp(-(t - ONSET) / tau))
    fa = np.where(t >= ONSET - 1e-9, 0.3, 0.0)
    return pd.DataFrame(
        {
            "controller": name,
            "k": k,
            "t": t,
            "mode": np.where(t < 0.3, 0, 1),
            "r_0": 1.0,
            "y_0": y + 0.002 * np.sin(40 * t),
            "ytrue_0": y,
            "x_0": y,
            "xhat_0": y,
            "u_0": np.clip(3 * (1 - y), -1.0, 1.0),
            "u_1": 0.1 * np.sin(10 * t),
            "fa_true_0": fa,
            "fa_hat_0": fa * 0.9,
            "fa_true_1": 0.0,
            "fa_hat_1": 0.0,
            "fs_true_0": 0.0,
            "fs_hat_0": np.nan,
            "delay": 1,
            "status": "optimal",
            "certified": 1.0 if name == "hftpc" else np.nan,
            "failed": False,
            "solve_ms": np.full(n, step_ms / 2),
            "step_ms": np.full(n, step_ms) + 0.01 * (k % 3),
            "iterations": 4,
            "gamma": 1.0,
            "vertex_set": "all",
            "fault_detected": t >= ONSET + 0.03 - 1e-9,
            "warmup": k == 0,
        }
    )


META = {
    "Ts": Ts,
    "u_min": [-1.0, -0.5],
    "u_max": [1.0, 0.5],
    "y_min": [None],
    "y_max": [1.5],
    "tracked_output": 0,
    "fault_onsets": [ONSET],
    "scenario": "synthetic",
    "band_abs": 0.02,
    "band_rel": 0.02,
}


def _run(meta: dict | None = None, hftpc_ms: float = 4.0, qp_ms: float = 1.0):
    meta = dict(META if meta is None else meta)
    df = pd.concat(
        [_steps("hftpc", 0.05, hftpc_ms), _steps("qp-mpc", 0.15, qp_ms)], ignore_index=True
    )
    ctrls = {}
    for name in ("hftpc", "qp-mpc"):
        ctrls[name] = summarize_controller(
            StepLog.from_frame(df[df["controller"] == name]),
            Ts=Ts,
            band_abs=0.02,
            band_rel=0.02,
            fault_onsets=[ONSET],
            steps_total=101,
            u_min=meta["u_min"],
            u_max=meta["u_max"],
            y_max=[1.5],
        ).to_dict()
    summary = {"scenario": "synthetic", "controllers": ctrls, "meta": meta}
    return df, summary


def test_table_has_the_table_4_4_rows_and_timing_rows() -> None:
    _, summary = _run()
    md = report.table_markdown(summary, summary["meta"])
    for row in report.TABLE_ROWS + report.TIMING_ROWS + (report.RATIO_ROW,):
        assert f"| {row} |" in md
    header = next(line for line in md.splitlines() if line.startswith("| Comparison results"))
    assert header == "| Comparison results | hftpc | qp-mpc |"
    assert "Dissertation" not in md
    assert "qp-mpc is faster" in md and "hftpc converges faster" in md
    assert "ε = 0.02 rad" in md


def test_table_is_deterministic_and_reads_nan_and_null_alike() -> None:
    _, summary = _run()
    a = report.table_markdown(summary, summary["meta"])
    b = report.table_markdown(summary, summary["meta"])
    raw = dict(summary)
    raw["controllers"] = {k: dict(v) for k, v in summary["controllers"].items()}
    raw["controllers"]["hftpc"]["metrics"] = {
        **summary["controllers"]["hftpc"]["metrics"],
        "convergence_time_s": float("nan"),
    }
    loaded = json.loads(json.dumps(json_safe(raw), allow_nan=False))
    assert a == b
    assert report.table_markdown(raw, raw["meta"]) == report.table_markdown(loaded, loaded["meta"])
    row = next(
        x for x in report.table_markdown(loaded, {}).splitlines() if "Convergence time (s)" in x
    )
    assert row.split("|")[2].strip() == "—"


def test_table_shows_dissertation_columns_and_unit() -> None:
    _, summary = _run()
    meta = {**summary["meta"], "dissertation_table": DISSERTATION, "output_unit": "m"}
    md = report.table_markdown(summary, meta)
    header = next(line for line in md.splitlines() if line.startswith("| Comparison results"))
    assert "Dissertation: MPC (QP)" in header and "Dissertation: HFTPC" in header
    assert "| Chattering interval of position (m) |" in md
    assert "(rad)" not in md.split("## Findings")[0].split("¹ The dissertation")[0]
    conv = next(line for line in md.splitlines() if line.startswith("| Convergence time (s)"))
    assert conv.rstrip().endswith("| 0.8 | 0.2 |")
    assert "parameters are lost" in md


def test_findings_follow_the_numbers_either_way() -> None:
    _, slow_hftpc = _run(hftpc_ms=4.0, qp_ms=1.0)
    _, fast_hftpc = _run(hftpc_ms=0.5, qp_ms=2.0)
    assert "Per solved step, qp-mpc is faster" in report.table_markdown(slow_hftpc, META)
    md = report.table_markdown(fast_hftpc, META)
    assert "Per solved step, hftpc is faster" in md
    ratio = next(line for line in md.splitlines() if line.startswith(f"| {report.RATIO_ROW}"))
    assert "| 0.254 |" in ratio  # median step 0.51 / 2.01 (warm-up excluded)


def test_write_atomic(tmp_path: Path) -> None:
    p = report.write_atomic(tmp_path / "sub" / "a.txt", "héllo")
    assert p.read_bytes() == "héllo".encode()
    report.write_atomic(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.txt"]


def _run_dir(tmp_path: Path) -> tuple[Path, pd.DataFrame, dict]:
    df, summary = _run()
    d = tmp_path / "run"
    (d / "figures").mkdir(parents=True)
    report.write_atomic(
        d / "manifest.json",
        json.dumps({"scenario": "synthetic", "seed": 0, "repo": "https://example.org/x"}),
    )
    report.write_atomic(d / "summary.json", json.dumps(json_safe(summary), allow_nan=False))
    report.write_atomic(d / "table.md", report.table_markdown(summary, summary["meta"]))
    return d, df, summary


def test_render_html_is_self_contained(tmp_path: Path) -> None:
    d, df, _ = _run_dir(tmp_path)
    plots.plot_outputs(df, META, d / "figures" / "outputs.png")
    out = report.render_html(d)
    text = out.read_text(encoding="utf-8")
    assert out == d / "report.html"
    assert "data:image/png;base64," in text
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text)
    assert "<script" not in text
    assert "<table>" in text and "<th>Comparison results</th>" in text
    assert "Chattering interval of position (rad)" in text
    assert "optimal: 101" in text  # status counts per controller
    assert "&#34;seed&#34;: 0" in text  # the manifest, pretty-printed (escaped)


def test_markdown_cells_are_escaped() -> None:
    html = report.markdown_to_html("| a | b |\n|---|---|\n| <script>x</script> | c \\| d |\n")
    assert "<script>" not in html and "&lt;script&gt;" in html
    assert "<td>c | d</td>" in html


def test_report_page_has_one_title_links_and_a_collapsed_manifest(tmp_path: Path) -> None:
    d, _, _ = _run_dir(tmp_path)
    text = report.render_html(d).read_text(encoding="utf-8")
    assert text.count("<h1>") == 1
    for f in ("steps.parquet", "summary.json", "table.md"):
        assert f'href="{f}"' in text
    assert re.search(r"<details><summary>manifest.json[^<]*</summary>\s*<pre>", text)


@pytest.mark.slow
def test_rebuild_reproduces_the_table(tmp_path: Path) -> None:
    d, df, summary = _run_dir(tmp_path)
    original = (d / "table.md").read_bytes()
    df.to_parquet(d / "steps.parquet")
    out = report.rebuild(d)
    assert (d / "table.md").read_bytes() == original
    assert [p.name for p in out["figures"]] == list(plots.FIGURES)
    assert all(p.stat().st_size > 1000 for p in out["figures"])
    assert out["report"].read_text(encoding="utf-8").count("data:image/png;base64,") == 6
    out2 = report.rebuild(d, plots=False)
    assert out2["figures"] == [] and (d / "table.md").read_bytes() == original


def test_rebuild_without_steps_or_summary_says_so(tmp_path: Path) -> None:
    d, _, _ = _run_dir(tmp_path)
    with pytest.raises(InputError, match="steps.parquet"):
        report.rebuild(d)
    with pytest.raises(InputError, match="not found"):
        report.rebuild(tmp_path / "nope")


def test_a_failed_design_reads_as_failed_not_as_zero_counts() -> None:
    summary = {"scenario": "s", "controllers": {
        "hftpc-offline": {"status": "failed", "run_status": "design_failed", "steps_run": 0,
                          "steps_total": 10, "failed_steps": 0, "uncertified_steps": 0,
                          "metrics": {}, "timing": {}},
        "qp-mpc": {"status": "ok", "run_status": "ok", "steps_run": 10, "steps_total": 10,
                   "failed_steps": 0, "uncertified_steps": 0, "metrics": {},
                   "timing": {"step_ms": {"median": 0.1, "n": 9}, "deadline_misses": 0}}}}
    rows = dict(report.table_rows(summary, {}))
    assert rows["Failed steps"] == ["—", "0"] and rows["Uncertified steps"] == ["—", "0"]
    assert rows["Deadline misses (step > Ts)"] == ["—", "0"]
    assert rows["Run status (steps run / total)"][0] == "failed, design_failed (0 / 10)"
