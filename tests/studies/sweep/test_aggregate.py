"""The sweep aggregate's step-time ratio: the sweep's subject over its reference (the
default pair keeps its key, step_time_sgm_ratio_hftpc_over_qp_mpc)."""

from __future__ import annotations

from hftpc_bench.studies.sweep.aggregate import aggregate, markdown


def test_the_sweep_ratio_names_the_pair_and_keeps_the_default_key() -> None:
    import pandas as pd

    rows = [{"controller": c, "success": True, "status": "ok", "timing.step_ms.median": ms}
            for c, ms in (("hftpc", 9.0), ("qp-mpc", 1.0), ("tube-mpc", 3.0))]
    plan = {"sweep": "s", "controllers": ["hftpc", "qp-mpc", "tube-mpc"], "axes": [],
            "tasks": [{"controller": r["controller"]} for r in rows]}
    tasks = pd.DataFrame(rows)
    agg = aggregate(plan, tasks)
    assert agg["step_time_sgm_ratio_hftpc_over_qp_mpc"] == agg["controllers"]["hftpc"][
        "step_ms_median_sgm"] / agg["controllers"]["qp-mpc"]["step_ms_median_sgm"]
    named = aggregate({**plan, "compare": ["tube-mpc", "qp-mpc"]}, tasks)
    assert "step_time_sgm_ratio_hftpc_over_qp_mpc" not in named
    assert named["step_time_sgm_ratio_tube_mpc_over_qp_mpc"] > 1
    md = markdown(named, tasks, {**plan, "compare": ["tube-mpc", "qp-mpc"]})
    assert "* ratio tube-mpc / qp-mpc: " in md and "ratio hftpc / qp-mpc" not in md
