"""reporting/ablation.py and reporting/lost_loop.py: the ablation section and the Findings
that attribute a gap and name a lost loop, from summary.json-shaped dicts."""

from __future__ import annotations

from hftpc_bench.reporting.ablation import (
    AblationPair,
    ablation_findings,
    ablation_pairs,
    ablation_section,
)
from hftpc_bench.reporting.lost_loop import lost_loop_sentences
from hftpc_bench.reporting.table import table_markdown

IAE = {"hftpc": 0.01, "qp-mpc": 0.02, "qp-plain": 0.41, "hftpc-plain": 0.21}
DESIGNS = {"hftpc": ("hftpc", "estimate", "h1"), "qp-mpc": ("qp-mpc", "estimate", "q1"),
           "qp-plain": ("qp-mpc", "none", "q1"), "hftpc-plain": ("hftpc", "none", "h1")}


def _meta(designs=DESIGNS):
    return {"output_unit": "rad", "designs": {
        n: {"base": b, "fault_accommodation": f, "settings": s}
        for n, (b, f, s) in designs.items()}}


def _ctrls(lost=None):
    out = {}
    for n, v in IAE.items():
        m = {"iae": v, "band": 0.02, "band_lost": (lost or {}).get(n, {})}
        out[n] = {"status": "ok", "metrics": m, "failed_steps": 1, "uncertified_steps": 7,
                  "steps_run": 400}
    return out


def test_pairs_need_the_same_base_and_other_settings():
    names = list(IAE)
    assert ablation_pairs(_meta(), names) == [AblationPair("hftpc", "hftpc", "hftpc-plain"),
                                              AblationPair("qp-mpc", "qp-mpc", "qp-plain")]
    other = {**DESIGNS, "qp-plain": ("qp-mpc", "none", "q2")}  # another horizon, say
    assert ablation_pairs(_meta(other), names) == [AblationPair("hftpc", "hftpc",
                                                                "hftpc-plain")]
    assert ablation_pairs({}, names) == [] and ablation_section(_ctrls(), {}, names) == []


def test_the_section_lists_each_pairs_iae_and_ratio():
    lines = ablation_section(_ctrls(), _meta(), list(IAE))
    assert lines[0] == "## Ablation: fault accommodation"
    assert "| qp-mpc | qp-mpc | 0.02 | qp-plain | 0.41 | 20.5 |" in lines
    assert "| hftpc | hftpc | 0.01 | hftpc-plain | 0.21 | 21 |" in lines


def test_the_findings_split_the_gap_between_estimator_and_controller():
    text = " ".join(ablation_findings(_ctrls(), _meta(), list(IAE)))
    assert "both with the estimate: IAE 0.01 vs 0.02; both without it: 0.21 vs 0.41" in text
    # gap 0.41 - 0.01 = 0.4: the estimate 0.39 on qp-mpc, 0.2 on hftpc; the controller
    # 0.01 with it, 0.2 without
    assert "a gap of 0.4" in text
    assert "0.39 (98%) of it measured on qp-mpc" in text
    assert "0.2 (50%) measured on hftpc" in text
    assert "0.01 (2%) with the estimate, 0.2 (50%) without it" in text
    assert "Fault estimate on qp-mpc: IAE 0.02 with it (qp-mpc) against 0.41 without it " \
           "(qp-plain): 20.5 times lower with it." in text


def test_one_pair_gives_its_effect_but_no_split():
    names = ["qp-mpc", "qp-plain"]
    found = ablation_findings(_ctrls(), _meta(), names)
    assert len(found) == 1 and "20.5 times lower" in found[0]


def test_a_lost_loop_is_named_with_its_counts_and_the_others_held():
    lost = {"hftpc": {"t_s": 2.0, "duration_s": 6.0, "steps": 300, "peak_abs_error": 3.3,
                      "failed_steps": 0, "uncertified_steps": 291, "entered": True}}
    s = lost_loop_sentences(_ctrls(lost), list(IAE), "rad")
    assert s[0].startswith("Lost loop: hftpc left the band ε = 0.02 rad for good at "
                           "t = 2.000 s")
    assert "peak |e| 3.3 rad; 0 failed and 291 uncertified steps in that stretch" in s[0]
    assert "(1 failed, 7 uncertified of its 400 steps)" in s[0]
    assert s[1].startswith("Held the loop: qp-mpc, qp-plain, hftpc-plain")
    assert lost_loop_sentences(_ctrls(), list(IAE), "rad") == []


def test_table_md_has_the_section_and_the_sentences():
    lost = {"qp-plain": {"t_s": 0.0, "duration_s": 8.0, "steps": 400, "peak_abs_error": 0.1,
                         "failed_steps": 0, "uncertified_steps": 0, "entered": False}}
    md = table_markdown({"controllers": _ctrls(lost)}, _meta())
    assert md.index("## Ablation: fault accommodation") < md.index("## Findings")
    assert "Lost loop: qp-plain never entered the band" in md
    assert "the dissertation's comparison" in md
