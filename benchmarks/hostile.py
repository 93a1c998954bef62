"""The hostile inputs of issue 18, tried through the real command line.

    python -m benchmarks.hostile          # prints one line per case, then `tried N, clean N`
    python -m benchmarks.hostile --issue27   # only the cases of benchmarks/hostile_reliability.py
    python -m benchmarks.hostile plugin      # only the cases whose label contains "plugin"

A case is clean when the command prints no traceback and either works (exit 0), or exits 2
naming the file (or option) at fault, or exits 3 with its run directory marked (manifest not
left `running`); exit 1 is reserved for a regression found by `regress`. Every case runs in a
fresh directory tree, and nothing may appear outside the case's output root (its working
directory); the SIGKILL case also checks that the flushed steps survive and that the directory
says the run did not complete. Exit code 0 iff every case is clean.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

TINY = """\
name: {name}
Ts: 0.1
steps: {steps}
model:
  modes:
    - A: [[1.0, 0.1], [0.0, 0.9]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0]]
  weights:
    Q0: [[1.0, 0.0], [0.0, 1.0]]
    R0: 1.0
  bounds: {{u_max: [5.0]}}
{extra}"""


def tiny(extra: str = "", steps: int = 12, name: str = "tiny") -> str:
    return TINY.format(extra=extra, steps=steps, name=name)


def big_model(n: int) -> str:
    rows = "[" + ", ".join("[" + ", ".join("0.9" if i == j else "0.0" for j in range(n)) + "]"
                           for i in range(n)) + "]"
    b = "[" + ", ".join("[0.1]" if i == n - 1 else "[0.0]" for i in range(n)) + "]"
    c = "[[" + ", ".join("1.0" if j == 0 else "0.0" for j in range(n)) + "]]"
    return (f"name: big\nTs: 0.1\nsteps: 5\nmodel:\n  modes:\n    - A: {rows}\n      B: {b}\n"
            f"      C: {c}\n  weights: {{Q0: 1.0, R0: 1.0}}\n  bounds: {{u_max: [5.0]}}\n"
            "controllers:\n  run: [hftpc]\n")


@dataclass
class Case:
    label: str
    setup: Callable[[Path], list[str]]  # writes the inputs, returns the CLI arguments
    names: str = ""  # what an exit-2 message must name (default: the first file argument)
    run_dir: str = ""  # the run directory an exit 3 must leave marked
    timeout: float = 120.0
    check: Callable[[Path, subprocess.CompletedProcess], str] | None = None  # extra: "" = ok


def w(root: Path, name: str, text: str | bytes) -> str:
    p = root / name
    p.parent.mkdir(parents=True, exist_ok=True)
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return name


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "hftpc_bench.cli", *args]


def run_cli(args: list[str], cwd: Path, timeout: float, env: dict | None = None):
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "MPLBACKEND": "Agg", **(env or {})})


def _done_run(root: Path, name: str) -> None:
    """A finished run to spoil (in process: the setup needs no second interpreter)."""
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies.run import run_scenario

    os.environ.setdefault("MPLBACKEND", "Agg")
    run_scenario(load_scenario(root / w(root, "ok.yaml", tiny())), out=root / name)


def _sweep(root: Path, name: str = "sw", out: str | None = None) -> list[str]:
    w(root, "base.yaml", tiny(steps=6))
    w(root, "sw.yaml", f"name: {name}\nbase: base.yaml\ncontrollers: [qp-mpc]\n"
                       "axes:\n  - key: seed\n    values: [1, 2]\n")
    return ["sweep", "sw.yaml", "--workers", "1", "-q"] + (["--out", out] if out else [])


def _baseline(root: Path, text: str | bytes) -> list[str]:
    w(root, "b.json", text)
    return ["regress", "--baseline", "b.json", "-q", "-s", "servo_network"]


def _good_baseline_with(change: Callable[[dict], None]) -> str:
    doc = json.loads((Path(__file__).resolve().parent.parent / "results" / "baseline.json")
                     .read_text())
    change(doc)
    return json.dumps(doc)


def _first_entry(doc: dict) -> dict:
    return next(iter(doc["scenarios"].values()))


def _symlinked_figures(root: Path) -> list[str]:
    _done_run(root, "r")
    outside = root.parent / "elsewhere"
    outside.mkdir(exist_ok=True)
    import shutil

    shutil.rmtree(root / "r" / "figures")
    (root / "r" / "figures").symlink_to(outside, target_is_directory=True)
    return ["report", "r"]


def _stale_pngs(root: Path) -> list[str]:
    _done_run(root, "r")
    return ["run", "ok.yaml", "--out", "r", "--force", "--no-plots", "-q"]


def _no_old_figures(root: Path, _p) -> str:
    return "old figures survived --force" if (root / "r" / "figures").exists() else ""


def _zero_part(root: Path) -> list[str]:
    args = _sweep(root, out="s")
    subprocess.run(cli(*args), cwd=root, capture_output=True, env={**os.environ,
                                                                   "MPLBACKEND": "Agg"})
    part = sorted((root / "s" / "parts").glob("*.parquet"))[0]
    part.write_bytes(b"")
    return args + ["--resume"]


def _truncated_cache(root: Path) -> list[str]:
    cache = root / "cache"
    os.environ["HFTPC_BENCH_CACHE"] = str(cache)
    w(root, "off.yaml", tiny("controllers:\n  run: [hftpc-offline]\n"))
    subprocess.run(cli("run", "off.yaml", "--out", "r0", "-q", "--no-plots"), cwd=root,
                   capture_output=True, env={**os.environ, "MPLBACKEND": "Agg"})
    for f in cache.rglob("*.npz"):
        f.write_bytes(f.read_bytes()[:100])
    return ["run", "off.yaml", "--out", "r1", "-q", "--no-plots"]


def _corrupt_steps(kind: str) -> Callable[[Path], list[str]]:
    def setup(root: Path) -> list[str]:
        _done_run(root, "r")
        p = root / "r" / "steps.parquet"
        data = {"truncated": p.read_bytes()[:200], "random": os.urandom(3000), "empty": b""}
        p.write_bytes(data[kind])
        return ["report", "r"]
    return setup


def _summary(text: str | bytes, cmd: str = "report") -> Callable[[Path], list[str]]:
    def setup(root: Path) -> list[str]:
        _done_run(root, "r")
        _done_run(root, "r2")
        w(root, "r/summary.json", text)
        return ["report", "r", "--no-plots"] if cmd == "report" else ["compare", "r", "r2"]
    return setup


def _bad_plan(root: Path) -> list[str]:
    subprocess.run(cli(*_sweep(root, out="s")), cwd=root, capture_output=True,
                   env={**os.environ, "MPLBACKEND": "Agg"})
    w(root, "s/plan.json", '{"sweep": "sw", "tasks": 5}')
    return ["report", "s"]


def _fifo(root: Path) -> list[str]:
    os.mkfifo(root / "fifo.yaml")
    return ["validate", "fifo.yaml"]


def _race(root: Path, p: subprocess.CompletedProcess) -> str:
    return ""  # the pair is judged in _race_case


CASES = [
    # 1. completed steps lost on a finite input
    Case("sine amplitude 1e308", lambda r: ["run", w(r, "s.yaml", tiny(
        "reference: {kind: sine, amplitude: 1.0e308, frequency: 1.0}\n")), "-q", "--out", "o"]),
    Case("step 1e308 -> -1e308", lambda r: ["run", w(r, "s.yaml", tiny(
        "reference: {kind: step, value: 1.0e308, final: -1.0e308, time: 0.5}\n")), "-q",
        "--out", "o"]),
    # 2. unbounded memory
    Case("validate n = 200", lambda r: ["validate", w(r, "big.yaml", big_model(200))],
         timeout=60),  # the time is printed; 2-5 s on an idle 2-core machine
    Case("run n = 60 with hftpc", lambda r: ["run", w(r, "big.yaml", big_model(60)), "-q",
                                             "--out", "o"], timeout=30),
    # 3. writes outside the output root
    Case("sweep name x/../../../escaped_sweep",
         lambda r: _sweep(r, name="x/../../../escaped_sweep"), names="sw.yaml"),
    Case("symlinked figures/ and report", _symlinked_figures, names="figures"),
    # 4. uncaught exceptions exit 1
    Case("binary baseline", lambda r: _baseline(r, os.urandom(500) + b"\xff")),
    Case("UTF-16 baseline", lambda r: _baseline(r, '{"a": 1}'.encode("utf-16"))),
    Case("baseline is a directory", lambda r: (os.mkdir(r / "bd"), ["regress", "--baseline",
                                               "bd", "-q", "-s", "servo_network"])[1],
         names="bd"),
    Case("baseline wrongly typed field", lambda r: _baseline(r, _good_baseline_with(
        lambda d: _first_entry(d)["controllers"]["hftpc"].update(trajectory=[1, 2])))),
    Case("baseline steps: -5", lambda r: _baseline(r, _good_baseline_with(
        lambda d: _first_entry(d).update(steps=-5)))),
    Case("regress --update to a read-only path", lambda r: [
        "regress", "--update", "--baseline", "/proc/hftpc-baseline.json", "-q", "-s",
        "servo_network"], names="/proc/hftpc-baseline.json"),
    # 6. stale files
    Case("--force --no-plots over an older run", _stale_pngs, check=_no_old_figures),
    Case("0-byte part, then --resume", _zero_part),
    Case("truncated offline-table cache", _truncated_cache),
    # 7. corrupt or hostile files
    Case("truncated steps.parquet", _corrupt_steps("truncated"), names="steps.parquet"),
    Case("random steps.parquet", _corrupt_steps("random"), names="steps.parquet"),
    Case("empty steps.parquet", _corrupt_steps("empty"), names="steps.parquet"),
    Case("binary summary.json to report", _summary(os.urandom(200) + b"\xff"),
         names="summary.json"),
    Case("binary summary.json to compare", _summary(b"\xff\xfe\x00", "compare"),
         names="summary.json"),
    Case("summary [] to report", _summary("[]"), names="summary.json"),
    Case("summary {} to compare", _summary("{}", "compare"), names="summary.json"),
    Case("malformed plan.json", _bad_plan, names="plan.json"),
    Case("sweep --out that is a file", lambda r: (w(r, "f", "x"), _sweep(r, out="f"))[1],
         names="f"),
    Case("--out on a read-only place", lambda r: ["run", w(r, "s.yaml", tiny()), "-q", "--out",
                                                   "/proc/hftpc-run"], names="/proc/hftpc-run"),
    Case("/dev/zero as a scenario", lambda r: ["validate", "/dev/zero"], names="/dev/zero",
         timeout=20),
    Case("a FIFO as a scenario", _fifo, timeout=20),
    # 8. validation holes
    Case("gaussian width 0", lambda r: ["validate", w(r, "s.yaml", tiny(
        "  switching:\n    kind: fuzzy\n    memberships:\n      - {shape: gaussian, width: 0}\n"
        ).replace("  bounds: {u_max: [5.0]}\n  switching", "  bounds: {u_max: [5.0]}\n"
                  "  switching"))]),
    Case("--steps 1000000000", lambda r: ["run", w(r, "s.yaml", tiny()), "--steps",
                                          "1000000000", "-q", "--out", "o"], names="--steps"),
    Case("--horizon 100000", lambda r: ["run", w(r, "s.yaml", tiny()), "--horizon", "100000",
                                        "-q", "--out", "o"], names="--horizon"),
    Case("controllers.run: []", lambda r: ["run", w(r, "s.yaml", tiny(
        "controllers:\n  run: []\n")), "-q", "--out", "o"]),
    Case("run: [qp-mpc, qp-mpc]", lambda r: ["run", w(r, "s.yaml", tiny(
        "controllers:\n  run: [qp-mpc, qp-mpc]\n")), "-q", "--out", "o"]),
    Case("-c qp-mpc twice", lambda r: ["run", w(r, "s.yaml", tiny()), "-c", "qp-mpc", "-c",
                                       "qp-mpc", "-q", "--out", "o"], names="--controller"),
    Case("steps: true", lambda r: ["validate", w(r, "s.yaml", tiny().replace(
        "steps: 12", "steps: true"))]),
    Case("frequency 1e308", lambda r: ["validate", w(r, "s.yaml", tiny(
        "reference: {kind: sine, amplitude: 1.0, frequency: 1.0e308}\n"))]),
    Case("50 MB description", lambda r: ["validate", w(r, "s.yaml", tiny(
        "description: " + "x" * 50_000_000 + "\n"))], timeout=20),
    Case("300-character name", lambda r: ["validate", w(r, "s.yaml", tiny(name="n" * 300))]),
]


def _snapshot(root: Path, inside: Path) -> set[str]:
    return {str(p) for p in root.rglob("*") if inside not in p.parents and p != inside}


def judge(case: Case, proc: subprocess.CompletedProcess, work: Path, args: list[str]) -> str:
    out = proc.stdout + proc.stderr
    if "Traceback" in out:
        return "traceback"
    rc = proc.returncode
    if rc == 2:
        files = [a for a in args if not a.startswith("-") and a not in (
            "run", "validate", "report", "compare", "sweep", "regress")]
        want = case.names or (files[0] if files else "")
        if want and want not in out:
            return f"exit 2 without naming {want!r}: {out.strip()[:200]}"
    elif rc == 3:
        if case.run_dir:
            m = work / case.run_dir / "manifest.json"
            if m.exists() and json.loads(m.read_text()).get("status") == "running":
                return "exit 3 with the manifest left 'running'"
        if not out.strip().startswith("error:") and "error:" not in out:
            return f"exit 3 without a message: {out.strip()[:200]}"
    elif rc != 0:
        return f"exit {rc}: {out.strip()[:200]}"
    if case.check:
        return case.check(work, proc)
    return ""


def try_case(case: Case, base: Path) -> tuple[str, str]:
    root = Path(tempfile.mkdtemp(dir=base))
    work = root / "a" / "b" / "work"  # the output root; escapes would land in a/ or root
    work.mkdir(parents=True)
    saved_env = dict(os.environ)  # a case's setup may name a plugin for its command
    saved = os.environ.get("HFTPC_BENCH_CACHE")
    os.environ["HFTPC_BENCH_CACHE"] = str(root / "cache")
    try:
        args = case.setup(work)
        before = _snapshot(root, work)
        t0 = time.perf_counter()
        try:
            proc = run_cli(cli(*args), work, case.timeout)
        except subprocess.TimeoutExpired:
            return "hang", f"no answer within {case.timeout:g} s"
        verdict = judge(case, proc, work, args)
        new = _snapshot(root, work) - before - {str(root / "cache")}
        new = {p for p in new if not p.startswith(str(root / "cache"))
               and not p.startswith(str(root / "elsewhere"))}
        if not verdict and new:
            verdict = f"wrote outside the output root: {sorted(new)[:3]}"
        if not verdict and (root / "elsewhere").exists() and any((root / "elsewhere").iterdir()):
            verdict = "wrote through a symbolic link"
        detail = f"exit {proc.returncode}, {time.perf_counter() - t0:.1f} s: " + (
            (proc.stdout + proc.stderr).strip().splitlines() or [""])[-1][:160]
        return verdict, detail
    finally:
        os.environ.clear()
        os.environ.update(saved_env)
        if saved is None:
            os.environ.pop("HFTPC_BENCH_CACHE", None)


def race_case(base: Path) -> tuple[str, str]:
    """Two runs into one --out at the same time: one runs, the other exits 2 naming it."""
    work = Path(tempfile.mkdtemp(dir=base))
    w(work, "s.yaml", tiny(steps=300))
    env = {**os.environ, "MPLBACKEND": "Agg"}
    procs = [subprocess.Popen(cli("run", "s.yaml", "--out", "o", "-q", "--no-plots"), cwd=work,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    rcs = sorted(p.returncode for p in procs)
    text = " ".join(o + e for o, e in outs)
    if "Traceback" in text:
        return "traceback", text[:200]
    if rcs != [0, 2] or "o" not in text:
        return f"exit codes {rcs}", text[:200]
    return "", f"exit codes {rcs}: " + [e for _, e in outs if e.strip()][0].strip()[:160]


def sigkill_case(base: Path) -> tuple[str, str]:
    """SIGKILL mid-run: the flushed steps stay, and the directory says it did not complete."""
    import pandas as pd

    work = Path(tempfile.mkdtemp(dir=base))
    w(work, "s.yaml", tiny(steps=3000))
    # a plugin qp-mpc with a 4 ms busy-wait per step (tests/plugins/slow_qp_mpc.py)
    env = {**os.environ, "MPLBACKEND": "Agg", "SLOW_QP_MPC_S": "0.004",
           "HFTPC_BENCH_PLUGINS": str(Path(__file__).resolve().parent.parent / "tests"
                                      / "plugins" / "slow_qp_mpc.py")}
    p = subprocess.Popen(cli("run", "s.yaml", "-c", "qp-mpc", "--out", "o", "-q"), cwd=work,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.time() + 60
    part = work / "o" / "steps.partial"
    while time.time() < deadline and len(list(part.glob("*.parquet"))) < 2:
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    files = sorted(part.glob("*.parquet"))
    rows = sum(len(pd.read_parquet(f)) for f in files)
    ks = pd.concat([pd.read_parquet(f) for f in files])["k"].tolist() if files else []
    if not files or ks != list(range(rows)):
        return "steps lost", f"{len(files)} chunk(s), {rows} rows"
    rep = run_cli(cli("report", "o", "--no-plots"), work, 120)
    out = rep.stdout + rep.stderr
    if "Traceback" in out or rep.returncode != 0 or "did not finish" not in out:
        return "not rebuilt", f"report: exit {rep.returncode}: {out.strip()[:200]}"
    status = json.loads((work / "o" / "manifest.json").read_text())["status"]
    got = json.loads((work / "o" / "summary.json").read_text())["controllers"]["qp-mpc"]
    if status != "incomplete" or got["steps_run"] != rows:
        return "not rebuilt", f"manifest {status}, {got['steps_run']} of {rows} steps"
    return "", f"{rows} steps kept in {len(files)} chunk(s); report rebuilt them: {status}"


def main() -> int:
    from benchmarks import hostile_reliability as more

    base = Path(tempfile.mkdtemp(prefix="hftpc-hostile-"))
    tried = clean = 0
    # `--issue27`: only the cases of benchmarks/hostile_reliability.py; else a substring of
    # the labels to try (default: all)
    only = sys.argv[1] if len(sys.argv) > 1 else ""
    old = [(c.label, lambda c=c: try_case(c, base)) for c in CASES] + [
        ("two runs into one --out", lambda: race_case(base)),
        ("SIGKILL mid-run", lambda: sigkill_case(base))]
    new = [(c.label, lambda c=c: try_case(c, base)) for c in more.CASES] + [
        (label, lambda fn=fn: fn(base)) for label, fn in more.FUNCTIONS]
    cases = new if only == "--issue27" else [c for c in old + new if only in c[0]]
    for label, fn in cases:
        try:
            verdict, detail = fn()
        except Exception as exc:  # noqa: BLE001 - the script itself must report, not stop
            verdict, detail = "setup failed", f"{type(exc).__name__}: {exc}"
        tried += 1
        clean += not verdict
        print(f"{'clean' if not verdict else 'NOT CLEAN (' + verdict + ')'}: {label}: {detail}",
              flush=True)
    print(f"tried {tried}, clean {clean}")
    return 0 if tried == clean else 1


if __name__ == "__main__":
    sys.exit(main())
