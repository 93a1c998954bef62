"""table.md compares the run's subject and reference (meta `compare`), any controllers:
the ratio row names them, the Findings compare them, the ablation attributes on their bases;
without a named pair, hftpc / qp-mpc as before."""

from __future__ import annotations

from hftpc_bench.reporting.ablation import ablation_findings
from hftpc_bench.reporting.pair_rows import ratio_row_name
from hftpc_bench.reporting.table import RATIO_ROW, table_markdown, table_rows


def _ctrl(wall: float, cpu: float, iae: float = 1.0) -> dict:
    return {"status": "ok", "steps_run": 10, "steps_total": 10, "failed_steps": 0,
            "uncertified_steps": 0, "metrics": {"iae": iae},
            "timing": {"step_ms": {"median": wall, "p99": wall, "n": 9},
                       "step_cpu_ms": {"median": cpu, "p99": cpu, "n": 9}}}


SUMMARY = {"scenario": "s", "controllers": {"hftpc": _ctrl(20.0, 5.0), "qp-mpc": _ctrl(0.1, 0.05),
                                            "tube-mpc": _ctrl(0.4, 0.2)}}


def test_without_a_named_pair_the_ratio_is_hftpc_over_qp_mpc() -> None:
    rows = dict(table_rows(SUMMARY, {}))
    assert RATIO_ROW == ratio_row_name() == "Per-step time ratio hftpc / qp-mpc (solver steps)"
    assert rows[RATIO_ROW] == ["100 by CPU time (wall 200)", "1 (reference)", ""]


def test_a_named_pair_is_the_ratio_row_and_the_findings() -> None:
    for meta, name, cells in (
            ({"compare": ["tube-mpc", "qp-mpc"]}, "tube-mpc / qp-mpc",
             ["", "1 (reference)", "4 by CPU time (wall 4)"]),
            ({"compare": ["qp-mpc", "tube-mpc"]}, "qp-mpc / tube-mpc",
             ["", "0.25 by CPU time (wall 0.25)", "1 (reference)"])):
        rows = dict(table_rows(SUMMARY, meta))
        assert RATIO_ROW not in rows
        assert rows[f"Per-step time ratio {name} (solver steps)"] == cells
        md = table_markdown(SUMMARY, meta)
        assert f"(ratio {name} = " in md and f"ratio {name} = " in md
        assert "ratio hftpc / qp-mpc" not in md
    # a named pair that did not run: the default pair (the scenario's run was cut down)
    assert RATIO_ROW in dict(table_rows(SUMMARY, {"compare": ["lqr", "qp-mpc"]}))


def test_a_pair_of_variants_without_the_default_pair() -> None:
    s = {"scenario": "s", "controllers": {"a": _ctrl(2.0, 1.0), "b": _ctrl(1.0, 0.5)}}
    assert not any(r.startswith("Per-step time ratio") for r, _ in table_rows(s, {}))
    rows = dict(table_rows(s, {"compare": ["b", "a"]}))
    assert rows["Per-step time ratio b / a (solver steps)"] == ["1 (reference)",
                                                                "0.5 by CPU time (wall 0.5)"]


def test_the_ablation_attributes_on_the_bases_of_the_named_pair() -> None:
    ctrls = {n: _ctrl(1.0, 1.0, iae) for n, iae in (("hftpc", 1.0), ("hftpc-none", 2.0),
                                                    ("qp-mpc", 3.0), ("qp-mpc-none", 5.0),
                                                    ("tube", 4.0), ("tube-none", 4.5))}
    designs = {n: {"base": n.removesuffix("-none"), "settings": "x",
                   "fault_accommodation": "none" if n.endswith("-none") else "estimate"}
               for n in ctrls}
    names = list(ctrls)
    default = ablation_findings(ctrls, {"designs": designs}, names)
    assert any(s.startswith("hftpc vs qp-mpc, both with the estimate") for s in default)
    named = ablation_findings(ctrls, {"designs": designs, "compare": ["tube", "qp-mpc"]}, names)
    assert any(s.startswith("tube vs qp-mpc, both with the estimate") for s in named)
