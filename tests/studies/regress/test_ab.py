"""The A/B timing gate: verdicts on fixed reference/current samples, confirmation in fresh
passes, the fallback when the reference cannot be timed, and one real A/B run against a
checkout of this code (regress/ab.py)."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np
import pytest

from hftpc_bench.studies.regress import ab, command
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS
from hftpc_bench.studies.regress.command import run_regress
from hftpc_bench.studies.regress.reference import Reference

from .conftest import FIXED_TIMING
from .support import SCEN, cli

REF = "0123456789abcdef0123456789abcdef01234567"
CHECKOUT = Path(__file__).resolve().parents[3]


def _side(samples: dict[str, np.ndarray]) -> dict:
    return {"samples": samples, "ms": samples, "cpu_share": 1.0,
            "coverage": {s: 1.0 for s in samples}, "calibration_ms": 1.0}


def _fixed_ab(factor: float, seed: int, pairs=None, signals=("step", "solve")) -> dict:
    """One A/B pass of fixed samples: the reference = the committed samples, the current =
    them x `factor` on `signals` (plus 2 % seeded noise on both sides)."""
    rng = np.random.default_rng(seed)
    fixed = json.loads(FIXED_TIMING.read_text())["controllers"]
    out = {}
    for ctrl in CONTROLLERS:
        if pairs is not None and (SCEN, ctrl) not in pairs:
            continue
        ref, cur = {}, {}
        for sig in ("step", "solve"):
            base = np.array(fixed[ctrl][sig]["normalized_samples"], float)
            ref[sig] = base * (1.0 + 0.02 * rng.random(base.size))
            f = factor if sig in signals else 1.0
            cur[sig] = base * f * (1.0 + 0.02 * rng.random(base.size))
        out[(SCEN, ctrl)] = {"ref": _side(ref), "cur": _side(cur), "same_steps": True,
                             "calibration_ms": 1.0}
    return out


@pytest.fixture
def with_reference(monkeypatch):
    """The gate with a reference 'checked out' (this checkout, never timed: the tests
    replace measure_ab)."""

    @contextlib.contextmanager
    def ref(_doc, directory=None):
        yield Reference(CHECKOUT, REF, f"commit {REF[:12]} (in this clone) in a temporary "
                                       "worktree")

    monkeypatch.setattr(command, "reference_code", ref)


def _patch_passes(monkeypatch, passes: list[dict]) -> list:
    asked = []

    def measure(_names, _steps, _seed, _repeats, _ref, _cur, pairs=None, progress=None,
                quick_more=True):
        asked.append(None if pairs is None else sorted(pairs))
        p = passes[len(asked) - 1]
        return p if pairs is None else {k: v for k, v in p.items() if k in set(pairs)}

    monkeypatch.setattr(ab, "measure_ab", measure)
    return asked


def _foreign_cpu(path: Path) -> None:
    doc = json.loads(path.read_text())
    doc["manifest"]["environment"]["cpu_model"] = "Intel(R) Xeon(R) Platinum 8375C"
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize(("factors", "verdict", "exit_code"), [
    ([1.6, 1.6], "slower", 1),  # flagged, confirmed in a fresh pass: fails
    ([1.6, 1.0], "same", 0),  # flagged once, not confirmed
    ([1.0], "same", 0),  # nothing flagged: no second pass
    ([1.05], "same", 0),  # within the threshold
])
@pytest.mark.slow
def test_ab_verdicts_on_fixed_samples(own_baseline: Path, monkeypatch, with_reference,
                                      factors, verdict, exit_code) -> None:
    """Judged against the reference timed in this job, so a baseline from another CPU
    does not stop a confirmed slowdown from failing."""
    _foreign_cpu(own_baseline)
    asked = _patch_passes(monkeypatch, [_fixed_ab(f, i) for i, f in enumerate(factors)])
    rep = run_regress(own_baseline, scenarios=[SCEN], fail_on_timing=True)
    assert len(asked) == len(factors)
    assert asked[0] is None and all(a == [(SCEN, c) for c in CONTROLLERS] for a in asked[1:])
    rows = [t for t in rep.timing if t.subject in CONTROLLERS]
    assert {t.verdict for t in rows} == {verdict}, rep.render()
    assert {t.threshold for t in rows} == {ab.AB_THRESHOLD}
    assert rep.exit_code == exit_code, rep.render()
    line = rep.verdict_line()
    assert f"timing (A/B in this job against reference {REF[:12]})" in line
    if verdict == "slower":
        assert "hftpc on kothare1996_angular (in the solver call)" in line
    assert rep.settings["timing"]["ab"]["reference"] == REF
    assert "Timing, A/B in this job" in rep.render()


@pytest.mark.slow
def test_ab_slowdown_outside_the_solver_and_busy_solve(own_baseline: Path, monkeypatch,
                                                       with_reference) -> None:
    """Only the step slower: named "outside the solver call"; a busy wall-time solve
    beside a judged step needs no further pass and leaves the pair judged."""
    passes = [_fixed_ab(1.6, i, signals=("step",)) for i in range(2)]
    asked = _patch_passes(monkeypatch, passes)
    rep = run_regress(own_baseline, scenarios=[SCEN], fail_on_timing=True)
    assert rep.exit_code == 1 and len(asked) == 2
    assert "(outside the solver call)" in rep.verdict_line()
    busy = _fixed_ab(1.0, 0)
    for pair in busy.values():
        pair["cur"]["coverage"]["solve"] = 0.1  # the solves preempted
    asked = _patch_passes(monkeypatch, [busy])
    rep = run_regress(own_baseline, scenarios=[SCEN], fail_on_timing=True)
    assert len(asked) == 1 and rep.exit_code == 0
    assert {t.verdict for t in rep.timing if t.signal == "solve"} == {"busy"}
    assert "pair(s) not judged" not in rep.verdict_line()


@pytest.mark.slow
def test_an_unusable_reference_falls_back_and_says_so(own_baseline: Path, monkeypatch,
                                                      with_reference) -> None:
    def broken(*_a, **_k):
        raise ab.ReferenceUnusable("the reference code failed (load): ImportError: x")

    monkeypatch.setattr(ab, "measure_ab", broken)
    _foreign_cpu(own_baseline)
    rep = run_regress(own_baseline, scenarios=[SCEN], fail_on_timing=True)
    line = rep.verdict_line()
    assert rep.reference is None and "could not be timed" in rep.reference_note
    assert "timing NOT judged" in line and "ImportError" in line
    assert "timing: ok" not in line


@pytest.mark.slow
def test_a_real_ab_run_against_a_checkout_of_this_code(baseline: Path, monkeypatch) -> None:
    """Both sides in fresh processes, the reference imported from --reference DIR (this
    checkout: the same code on both sides). The timing verdict depends on the machine's
    load, so only what ran is asserted, never the verdict."""
    from hftpc_bench.studies.regress import reference

    monkeypatch.setattr(command, "reference_code", reference.reference_code)
    res = cli("--baseline", str(baseline), "--scenarios", SCEN, "--reference", str(CHECKOUT),
              "--repeats", "1", "--max-passes", "1")
    assert res.exit_code == 0, res.output
    assert "A/B in this job against reference " in res.output, res.output
    assert "Timing, A/B in this job" in res.output
    assert "could not be timed" not in res.output


def test_reference_dir_must_be_a_checkout(baseline: Path, tmp_path: Path, monkeypatch) -> None:
    from hftpc_bench.studies.regress import reference

    monkeypatch.setattr(command, "reference_code", reference.reference_code)
    res = cli("--baseline", str(baseline), "--scenarios", SCEN, "--reference", str(tmp_path))
    assert res.exit_code == 2 and "not a checkout" in res.output
