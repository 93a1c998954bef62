"""Two run directories side by side, with ratios of their headline figures."""

from __future__ import annotations

from pathlib import Path

from hftpc_bench.evaluation.signals import FLOAT_NOISE
from hftpc_bench.reporting.cells import fmt_value
from hftpc_bench.storage.run_dir import read_json_object

ROWS = (
    ("convergence time (s)", ("metrics", "convergence_time_s")),
    ("convergence time, faulty (s)", ("metrics", "convergence_time_faulty_s")),
    ("IAE", ("metrics", "iae")),
    ("ISE", ("metrics", "ise")),
    ("chattering index", ("metrics", "chattering_index")),
    ("max violation", ("metrics", "max_violation")),
    ("solve ms median, solver steps", ("timing", "solve_ms", "median")),
    ("step ms median, solver steps", ("timing", "step_ms", "median")),
    ("step ms p99, solver steps", ("timing", "step_ms", "p99")),
    ("deadline misses", ("timing", "deadline_misses")),
    ("failed steps", ("failed_steps",)),
    ("uncertified steps", ("uncertified_steps",)),
)


def _get(d, path):
    for key in path:
        if not isinstance(d, dict):
            return None
        d = d.get(key)
    return d


def _with_n(v, entry, path) -> str:
    """A percentile cell with the number of samples it is over ("1.2 (n=25)")."""
    n = _get(entry, (*path[:-1], "n")) if path[-1] in ("median", "p95", "p99") else None
    return fmt_value(v) if v is None or n is None else f"{fmt_value(v)} (n={n})"


#: a ratio of two such figures, or of one to a real value, is not printed
NOISE = FLOAT_NOISE


def _steps_of(s: dict) -> object:
    meta = s.get("meta") if isinstance(s.get("meta"), dict) else {}
    return meta.get("steps")


def different_runs(a: dict, b: dict) -> list[str]:
    """Why the two runs are not the same experiment: scenario name or content hash, number
    of steps or seed differ (a 400-step run against a 100-step one compares two horizons)."""
    out = []
    if a.get("scenario") != b.get("scenario"):
        out.append(f"the scenarios differ ({a.get('scenario')} vs {b.get('scenario')})")
    elif a.get("scenario_hash") != b.get("scenario_hash"):
        out.append(f"the scenario files differ (hash {a.get('scenario_hash')} vs "
                   f"{b.get('scenario_hash')})")
    if _steps_of(a) != _steps_of(b):
        out.append(f"the runs have different lengths ({_steps_of(a)} vs {_steps_of(b)} "
                   "steps)")
    if a.get("seed") != b.get("seed"):
        out.append(f"the seeds differ ({a.get('seed')} vs {b.get('seed')})")
    return out


def ratio_cell(va: object, vb: object) -> tuple[str, bool]:
    """(B/A as printed, whether it is a ratio): "noise" when either figure is float noise
    (|v| < NOISE) and they are not both exactly 0; "—" when a figure is missing."""
    if not (isinstance(va, (int, float)) and isinstance(vb, (int, float))) or isinstance(
            va, bool) or isinstance(vb, bool):
        return fmt_value(None), False
    if va == 0 and vb == 0:
        return "same (0)", False
    if abs(va) < NOISE or abs(vb) < NOISE:
        return "noise", False
    return fmt_value(vb / va), True


def compare_runs(run_a: Path | str, run_b: Path | str) -> str:
    a = read_json_object(Path(run_a) / "summary.json", "controllers")
    b = read_json_object(Path(run_b) / "summary.json", "controllers")
    lines = [f"A = {run_a} ({a.get('scenario')}), B = {run_b} ({b.get('scenario')})", ""]
    differ = different_runs(a, b)
    mark = " *" if differ else ""
    if differ:
        lines += [f"WARNING: {'; '.join(differ)}: the ratios (marked *) compare two "
                  "different experiments.", ""]
    names = [n for n in a["controllers"] if n in b["controllers"]]
    header = "| metric | " + " | ".join(f"{n}: A | {n}: B | {n}: B/A" for n in names) + " |"
    lines += [header, "|" + "---|" * (1 + 3 * len(names))]
    for label, path in ROWS:
        cells = [label]
        for n in names:
            va, vb = _get(a["controllers"][n], path), _get(b["controllers"][n], path)
            text, is_ratio = ratio_cell(va, vb)
            ea, eb = a["controllers"][n], b["controllers"][n]
            cells += [_with_n(va, ea, path), _with_n(vb, eb, path),
                      text + (mark if is_ratio else "")]
        lines.append("| " + " | ".join(cells) + " |")
    only = sorted(set(a["controllers"]) ^ set(b["controllers"]))
    if only:
        lines.append("")
        lines.append("controllers in one run only: " + ", ".join(only))
    return "\n".join(lines)
