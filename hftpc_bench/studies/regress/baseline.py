"""The baseline file: its compact JSON document, reading and checking it, its deterministic
digest and update history, and the environment comparison that decides how strictly the
deterministic gates compare.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hftpc_bench.errors import InputError, NoBaselineError
from hftpc_bench.evaluation.metrics import json_safe, timing_stats
from hftpc_bench.storage.environment import environment
from hftpc_bench.storage.run_dir import read_json, utc_now, write_atomic
from hftpc_bench.studies.regress import timing_gate as tg
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS
from hftpc_bench.studies.regress.measure import CALIB_DESCRIPTION, Calibration
from hftpc_bench.studies.regress.timing import coverage

SCHEMA = "hftpc-bench/regress-baseline"
SCHEMA_VERSION = 2
#: versions this one reads (1: step timing only, no digest or update history)
READABLE_VERSIONS = (1, 2)
DEFAULT_BASELINE = Path("results/baseline.json")
SIG_DIGITS = 12  # trajectories and metrics in the baseline
TIMING_DIGITS = 5


def _round(v: float, digits: int) -> float | None:
    f = float(v)
    if not math.isfinite(f):
        return None
    return float(f"{f:.{digits}g}")


def _rounded_list(a: np.ndarray, digits: int) -> list[float | None]:
    return [_round(v, digits) for v in np.asarray(a, float).ravel()]


def _signal_doc(passes: Sequence[dict], key: tuple[str, str], sig: str, floor: float) -> dict:
    """One signal of one pair in the baseline: the pooled samples of the unchanged passes,
    their leave-one-out changes and the threshold those imply."""
    per_pass = [p[key]["samples"][sig] for p in passes]
    norm = tg.pooled(per_pass)
    fin = norm[np.isfinite(norm)]
    changes = tg.pass_changes(per_pass)
    return {"ms": json_safe(timing_stats(tg.pooled([p[key]["ms"][sig] for p in passes]))),
            "coverage": _round(min(coverage(p[key])[sig] for p in passes), 3),
            "normalized_median": _round(float(np.median(fin)), TIMING_DIGITS)
            if fin.size else None,
            "normalized_samples": _rounded_list(norm, TIMING_DIGITS),
            "n_samples": int(fin.size),
            "pass_changes": [_round(c, 4) for c in changes],
            "threshold": _round(tg.noise_threshold(changes, floor), 4) if changes else None}


def baseline_document(runs: dict, calib: Calibration, settings: dict,
                      passes: Sequence[dict]) -> dict:
    """The compact JSON form of a run: rounded trajectories, per-step timings pooled over
    the unchanged timing `passes` (the first is `runs` itself)."""
    cal = calib.median_ms
    floor = float(settings["timing"]["threshold"])
    scenarios = {}
    for name, s in runs.items():
        ctrls = {}
        for ctrl, rec in s["controllers"].items():
            best = tg.pooled([p[(name, ctrl)]["ms"]["step"] for p in passes])
            sigs = {sig: _signal_doc(passes, (name, ctrl), sig, floor)
                    for sig in rec["samples_repeats"]}
            ctrls[ctrl] = {
                "run_status": rec["run_status"],
                "steps_run": rec["steps_run"],
                "status_counts": rec["status_counts"],
                "certified_steps": rec["certified_steps"],
                "uncertified_steps": rec["uncertified_steps"],
                "failed_steps": rec["failed_steps"],
                "solver": rec["solver"],
                "iterations": rec["iterations"],
                "metrics": {k: (None if v is None else _round(v, SIG_DIGITS))
                            for k, v in rec["metrics"].items()},
                "trajectory": {c: _rounded_list(v, SIG_DIGITS)
                               for g in ("x", "u") for c, v in rec[g].items()},
                "timing": {
                    "step_ms": json_safe(timing_stats(best)),
                    "repeats": int(rec["samples_repeats"]["step"].shape[0]),
                    "cpu_share": _round(min(p[(name, ctrl)]["cpu_share"] for p in passes), 3),
                    "loop_cpu_share": _round(min(p[(name, ctrl)].get(
                        "loop_cpu_share", p[(name, ctrl)]["cpu_share"]) for p in passes), 3),
                    "passes": len(passes),
                    **sigs,
                },
            }
        scenarios[name] = {k: s[k] for k in ("file", "content_hash", "steps", "seed", "Ts")}
        scenarios[name]["controllers"] = ctrls
    return json_safe({
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "created": utc_now(),
        "manifest": {"environment": environment(), "command_line": list(sys.argv),
                     "settings": settings},
        "calibration": {"description": CALIB_DESCRIPTION, "median_ms": _round(cal, 6),
                        "cpu_share": _round(calib.cpu_share, 3),
                        "n": len(calib.samples_ms),
                        "block_medians_ms": [_round(v, 4) for v in calib.block_medians_ms]},
        "scenarios": scenarios,
    })


def compact_json(obj: Any, indent: int = 0) -> str:
    """JSON with nesting indented but every list of numbers on one line (small, diffable)."""
    pad, inner = " " * indent, " " * (indent + 2)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {compact_json(v, indent + 2)}"
                 for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list)) for v in obj):
        return ("[\n" + ",\n".join(inner + compact_json(v, indent + 2) for v in obj) + "\n"
                + pad + "]")
    return json.dumps(obj, allow_nan=False)


def deterministic_part(doc: Mapping) -> dict:
    """Everything of a baseline but its timings: what a timing-only update must keep."""
    out = {}
    for name, sd in (doc.get("scenarios") or {}).items():
        out[name] = {k: v for k, v in sd.items() if k != "controllers"}
        out[name]["controllers"] = {c: {k: v for k, v in e.items() if k != "timing"}
                                    for c, e in (sd.get("controllers") or {}).items()}
    return out


def deterministic_digest(doc: Mapping) -> str:
    """sha256 of the deterministic part, canonical JSON (sorted keys)."""
    import hashlib

    text = json.dumps(deterministic_part(doc), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def integrity_problems(doc: Mapping) -> list[str]:
    """Whether the deterministic part is the one the last update recorded, and whether no
    timing-only update changed it (each such update keeps its predecessor's digest)."""
    man = doc.get("manifest") or {}
    recorded = man.get("deterministic_sha256")
    if recorded is None:
        return []  # a version-1 baseline: nothing recorded to check against
    out = []
    now = deterministic_digest(doc)
    if now != recorded:
        out.append(f"the deterministic part differs from the one recorded by the last update "
                   f"(sha256 {now[:12]} != {str(recorded)[:12]}): edited outside `regress "
                   f"--update`; re-record it with --update")
    history = man.get("history") or []
    for prev, h in zip(history, history[1:], strict=False):
        if h.get("kind") == "timing" and h.get("deterministic_sha256") != prev.get(
                "deterministic_sha256"):
            out.append(f"the timing-only update of {h.get('created')} "
                       f"({h.get('reason')!r}) changed the deterministic part")
    if history and history[-1].get("deterministic_sha256") != recorded:
        out.append("the update history's last digest is not the baseline's")
    return out


def write_baseline(path: Path | str, doc: dict) -> Path:
    """Atomically; world-readable like any checked-in file (mkstemp creates 0600)."""
    out = write_atomic(path, compact_json(doc) + "\n")
    out.chmod(0o644)
    return out


def load_baseline(path: Path | str) -> dict:
    """The baseline, or NoBaselineError (exit 2) saying what is wrong with it."""
    path = Path(path)
    if not path.exists():
        raise NoBaselineError("no baseline; record one with `hftpc-bench regress --update "
                              "--reason \"first\"` (runs the set, a few minutes, and writes "
                              "this file; `--baseline FILE` names another)", file=str(path))
    try:
        doc = read_json(path)
    except InputError as exc:
        raise NoBaselineError(exc.detail, file=str(path), line=exc.line) from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise NoBaselineError(f"not a regress baseline (expected schema '{SCHEMA}')",
                              file=str(path))
    if doc.get("schema_version") not in READABLE_VERSIONS:
        raise NoBaselineError(f"baseline schema version {doc.get('schema_version')!r}, this "
                              f"version reads {SCHEMA_VERSION}; re-record it with --update",
                              file=str(path), key="schema_version")
    scen = doc.get("scenarios")
    if not isinstance(scen, dict) or not scen:
        raise NoBaselineError("the baseline holds no scenarios", file=str(path), key="scenarios")
    for name, s in scen.items():
        ok = (isinstance(s, dict) and _count(s.get("steps"))
              and isinstance(s.get("controllers"), dict)
              and all(isinstance(s["controllers"].get(c), dict) for c in CONTROLLERS))
        if not ok:
            raise NoBaselineError("malformed entry (needs steps >= 1 and both controllers)",
                                  file=str(path), key=f"scenarios.{name}")
        for c in CONTROLLERS:
            e = s["controllers"][c]
            missing = [k for k in ("run_status", "steps_run", "status_counts", "trajectory",
                                   "metrics", "iterations", "timing") if k not in e]
            if missing:
                raise NoBaselineError(f"missing {', '.join(missing)}", file=str(path),
                                      key=f"scenarios.{name}.controllers.{c}")
            for key, kind in _ENTRY_TYPES.items():  # the comparison reads them as these
                if not isinstance(e[key], kind) or isinstance(e[key], bool):
                    raise NoBaselineError(f"must be a {_ENTRY_WORDS[key]} (got "
                                          f"{type(e[key]).__name__})", file=str(path),
                                          key=f"scenarios.{name}.controllers.{c}.{key}")
            if not all(isinstance(v, list) for v in e["trajectory"].values()):
                raise NoBaselineError("every trajectory signal must be a list", file=str(path),
                                      key=f"scenarios.{name}.controllers.{c}.trajectory")
    return doc


_ENTRY_TYPES = {"run_status": str, "steps_run": int, "status_counts": dict, "trajectory": dict,
                "metrics": dict, "iterations": list, "timing": dict}
_ENTRY_WORDS = {"run_status": "string", "steps_run": "integer", "status_counts": "mapping",
                "trajectory": "mapping", "metrics": "mapping", "iterations": "list",
                "timing": "mapping"}


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def writable_target(path: Path) -> None:
    """--update writes `path` at the end of a long run: refuse up front (exit 2) what cannot
    be written, rather than fail after the run."""
    if path.is_dir():
        raise NoBaselineError("is a directory; name the baseline file", file=str(path))
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():  # results/ in a fresh directory (an installed wheel's user)
        try:
            parent.mkdir(parents=True)
        except OSError as exc:
            raise NoBaselineError(f"the directory {parent} does not exist and cannot be "
                                  f"created ({exc.strerror or exc})", file=str(path)) from None
    import tempfile

    try:  # a real probe: os.access says yes to root on a read-only mount
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise NoBaselineError(f"cannot be written ({exc.strerror or exc})", file=str(path)) \
            from None


def _env_key(env: Mapping) -> dict:
    """What must match for iteration counts to be compared exactly."""
    return {"versions": env.get("versions"), "python": env.get("python"),
            "cpu_model": env.get("cpu_model"), "platform": env.get("platform")}


def env_diff(a: Mapping, b: Mapping) -> list[str]:
    ka, kb = _env_key(a), _env_key(b)
    out = []
    va, vb = ka.pop("versions") or {}, kb.pop("versions") or {}
    for pkg in sorted(set(va) | set(vb)):
        if va.get(pkg) != vb.get(pkg):
            out.append(f"{pkg} {va.get(pkg)} -> {vb.get(pkg)}")
    for k in ka:
        if ka[k] != kb[k]:
            out.append(f"{k} {ka[k]!r} -> {kb[k]!r}")
    return out


def history_entry(kind: str, reason: str | None, digest: str, env: Mapping) -> dict:
    return {"created": utc_now(), "kind": kind, "reason": reason or "",
            "deterministic_sha256": digest, "git_commit": env.get("git_commit")}


def previous_history(path: Path) -> list:
    """The update history of the baseline a full update replaces (none if unreadable)."""
    try:
        return list((load_baseline(path).get("manifest") or {}).get("history") or [])
    except NoBaselineError:
        return []


def timing_only_document(doc: dict, base_doc: dict) -> dict:
    """`doc`'s timings on `base_doc`'s deterministic part, kept verbatim."""
    out = json.loads(json.dumps(base_doc))
    for name, sd in out["scenarios"].items():
        if name in doc["scenarios"]:
            for ctrl, e in sd["controllers"].items():
                e["timing"] = doc["scenarios"][name]["controllers"][ctrl]["timing"]
    man = out.setdefault("manifest", {})
    man["timing_environment"] = doc["manifest"]["environment"]
    man["settings"] = doc["manifest"]["settings"]
    man["command_line"] = doc["manifest"]["command_line"]
    out["calibration"] = doc["calibration"]
    out["schema_version"] = SCHEMA_VERSION
    out["created"] = doc["created"]
    return out
