"""`hftpc-bench report RUN_DIR` on a run that never finished: rebuild it from steps.partial/.

A run that was killed, or whose results could not be written (a full disk), keeps the rows
it flushed while the loops ran in steps.partial/<controller>-<first step>.parquet. From them
and the scenario file named in its manifest this writes steps.parquet, summary.json (status
`incomplete`, each controller's steps as far as they were flushed), table.md and the page,
and marks the manifest `incomplete` (docs/bad-inputs.md).
"""

from __future__ import annotations

from pathlib import Path

from hftpc_bench.errors import InputError
from hftpc_bench.storage.run_dir import read_json, read_parquet, write_json, writer_state

PARTIAL_DIR = "steps.partial"


def needs_recovery(run_dir: Path) -> bool:
    """No summary.json, flushed rows in steps.partial/ and no writer at work."""
    run_dir = Path(run_dir)
    return (run_dir.is_dir() and not (run_dir / "summary.json").exists()
            and any((run_dir / PARTIAL_DIR).glob("*.parquet"))
            and writer_state(run_dir)[0] != "running")


def _partial_runs(run_dir: Path, names: list[str]) -> dict[str, object]:
    """Each controller's flushed rows, in step order, as one DataFrame (consecutive steps
    from 0 only: a gap ends what can be trusted)."""
    import pandas as pd

    by: dict[str, list] = {}
    for f in sorted((run_dir / PARTIAL_DIR).glob("*.parquet")):
        df = read_parquet(f)
        if len(df) and "controller" in df.columns:
            by.setdefault(str(df["controller"].iloc[0]), []).append(df)
    out = {}
    for name in [n for n in names if n in by] + [n for n in by if n not in names]:
        df = pd.concat(by[name], ignore_index=True).sort_values("k", kind="stable")
        ks = df["k"].to_numpy()
        good = int((ks == range(len(ks))).cumprod().sum()) if len(ks) else 0
        out[name] = df.iloc[:good].reset_index(drop=True)
    return out


def recover_run(run_dir: Path | str, *, plots: bool = True) -> dict:
    """Rebuild an unfinished run from steps.partial/; returns write_report's paths plus the
    step counts recovered per controller."""
    from dataclasses import replace

    import pandas as pd

    from hftpc_bench.evaluation.step_log import StepLog
    from hftpc_bench.loop.closed_loop import ControllerRun
    from hftpc_bench.reporting.rebuild import write_report
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.storage.run_dir import write_parquet
    from hftpc_bench.studies.run import build_run_summary

    run_dir = Path(run_dir)
    mpath = run_dir / "manifest.json"
    if not mpath.exists():
        raise InputError("manifest.json not found, so the scenario of the flushed steps in "
                         "steps.partial/ is unknown", file=str(run_dir))
    manifest = read_json(mpath)
    if not isinstance(manifest, dict) or not manifest.get("scenario_file"):
        raise InputError("key 'scenario_file' is missing, so the run cannot be rebuilt",
                         file=str(mpath))
    sc = load_scenario(manifest["scenario_file"])
    if manifest.get("scenario_hash") and sc.content_hash != manifest["scenario_hash"]:
        raise InputError(f"the scenario file {manifest['scenario_file']} has changed since the "
                         "run (its hash differs), so the flushed steps cannot be summarized "
                         "against it", file=str(mpath))
    sc = replace(sc, steps=int(manifest.get("steps") or sc.steps),
                 seed=int(manifest.get("seed", sc.seed)))
    frames = _partial_runs(run_dir, list(manifest.get("controllers") or []))
    runs = [ControllerRun(name, StepLog.from_frame(df), len(df), "interrupted",
                          message="rebuilt from steps.partial/: the run stopped without "
                                  f"finishing after {len(df)} flushed steps")
            for name, df in frames.items()]
    errors: list[str] = []
    typed = build_run_summary(sc, runs, "incomplete", errors)
    summary = typed.to_dict()
    df = pd.concat(list(frames.values()), ignore_index=True)
    write_parquet(run_dir / "steps.parquet", df)
    write_json(run_dir / "summary.json", summary)
    out = write_report(run_dir, summary, df, plots=plots)
    manifest.update({"status": "incomplete", "rebuilt_from": PARTIAL_DIR,
                     "previous_status": manifest.get("status")})
    if errors:
        manifest["errors"] = errors
    write_json(mpath, manifest)
    out["recovered"] = {name: len(f) for name, f in frames.items()}
    return out
