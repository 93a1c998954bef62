"""The hostile cases of issue 27 (run-dir ownership, plugins that exit or hang, suites, path
escapes, the API, messages), judged like benchmarks/hostile.py's and run by its `main`.

Each case is a `hostile.Case` (CLI arguments, what an exit 2 must name, an extra check), or
a function returning (verdict, detail) for the ones that need several processes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.hostile import Case, cli, run_cli, tiny, w

PLUGIN = str(Path(__file__).resolve().parent / "hostile_plugin.py")


def _env(mode: str) -> None:
    """The case's command sees the hostile plugin in `mode` (its environment is os.environ)."""
    os.environ["HFTPC_BENCH_PLUGINS"] = PLUGIN
    os.environ["HOSTILE_PLUGIN"] = mode


def _plugin_run(mode: str, *extra: str) -> callable:
    def setup(root: Path) -> list[str]:
        _env(mode)
        return ["run", w(root, "s.yaml", tiny()), "-c", "qp-mpc", "-c", "robust-qp-mpc",
                "--out", "o", "-q", "--no-plots", *extra]
    return setup


def _summary(root: Path) -> dict:
    return json.loads((root / "o" / "summary.json").read_text())


def _manifest(root: Path, d: str = "o") -> dict:
    return json.loads((root / d / "manifest.json").read_text())


def _user_files(root: Path) -> list[str]:
    (root / "figures").mkdir()
    w(root, "figures/thesis.png", b"mine")
    w(root, "report.html", "mine")
    return ["run", w(root, "s.yaml", tiny()), "--out", ".", "-q", "--no-plots"]


def _user_files_kept(root: Path, _p) -> str:
    if (root / "report.html").read_text() != "mine" or not (root / "figures/thesis.png").exists():
        return "the user's files were touched"
    return "" if not (root / "manifest.json").exists() else "a run was written into the folder"


def _force_keeps_user_file(root: Path) -> list[str]:
    from benchmarks.hostile import _done_run

    _done_run(root, "r")
    w(root, "r/figures/mine.png", b"mine")
    w(root, "r/notes.txt", "mine")
    return ["run", "ok.yaml", "--out", "r", "--force", "--no-plots", "-q"]


def _force_kept(root: Path, _p) -> str:
    if not (root / "r/figures/mine.png").exists() or not (root / "r/notes.txt").exists():
        return "--force removed a file no run wrote"
    if (root / "r/figures/inputs.png").exists():
        return "--force left the old run's figures"
    return ""


def _exit_recorded(root: Path, p) -> str:
    c = _summary(root)["controllers"]
    q = c["qp-mpc"]
    if "sys.exit" not in q.get("message", "") or q.get("steps_run") != 3:
        return f"qp-mpc: {q.get('run_status')} {q.get('message')!r}"
    return "" if c["robust-qp-mpc"].get("steps_run") == 12 else "the other controller lost"


def _interrupted(root: Path, p) -> str:
    m = _manifest(root)
    if p.returncode != 3 or m["status"] != "interrupted" or not (root / "o/steps.parquet").exists():
        return f"exit {p.returncode}, manifest {m['status']}"
    return "" if len(p.stderr.strip().splitlines()) == 1 else "more than one line"


def _timeout_recorded(root: Path, p) -> str:
    m, q = _manifest(root), _summary(root)["controllers"]["qp-mpc"]
    if m["status"] != "complete" or q.get("run_status") != "timeout":
        return f"manifest {m['status']}, qp-mpc {q.get('run_status')}"
    return ""


def _fail_not_ok(root: Path, p) -> str:
    q = _summary(root)["controllers"]["qp-mpc"]
    return "" if q["status"] == "failed" and q["failed_steps"] == 11 else f"status {q['status']}"


def _negative_invalid(root: Path, p) -> str:
    import pandas as pd

    df = pd.read_parquet(root / "o/steps.parquet")
    q = df[df.controller == "qp-mpc"]
    events = [e["event"] for e in _summary(root)["controllers"]["qp-mpc"].get("events", [])]
    if (q["solve_ms"] < 0).any() or "invalid_solve_time" not in events:
        return "a negative solve time was recorded as data"
    return ""


def _json_stdout(root: Path, p) -> str:
    try:
        json.loads(p.stdout)
    except ValueError:
        return f"stdout is not JSON: {p.stdout[:80]!r}"
    return ""


def _short_output(root: Path, p) -> str:
    n = len(p.stdout + p.stderr)
    return "" if n < 2000 else f"{n} characters of output (the input echoed)"


def _set(root: Path, name: str = "tinyset", extra: str = "", problem: str | bytes = "") -> str:
    w(root, "p.yaml", problem or tiny(steps=6))
    return w(root, "set.yaml", f"name: {name}\ncontrollers: [qp-mpc]\nproblems:\n  - file: "
                               f"p.yaml\n    provenance: hostile\n{extra}")


def _suite_figures_link(root: Path) -> list[str]:
    outside = root.parent / "elsewhere"
    outside.mkdir(exist_ok=True)
    (root / "out").mkdir()
    (root / "out" / "figures").symlink_to(outside, target_is_directory=True)
    return ["suite", _set(root), "--out", "out", "--workers", "1", "-q"]


def _generate(root: Path) -> list[str]:
    w(root, "set.yaml", "name: big\ncontrollers: [qp-mpc]\ngenerate: {count: 10000, seed: 1, "
                        "n: [200, 200], m: [1, 2], L: [20, 20]}\n")
    return ["suite", "set.yaml", "-q", "--workers", "1"]


def _long_axis(root: Path) -> list[str]:
    w(root, "base.yaml", tiny(steps=6))
    values = ", ".join(str(i) for i in range(200_000))
    return ["sweep", w(root, "sw.yaml", f"name: sw\nbase: base.yaml\ncontrollers: [qp-mpc]\n"
                                        f"axes:\n  - key: seed\n    values: [{values}]\n"),
            "--workers", "1", "-q"]


_held: list = []


def _held_baseline_lock(root: Path) -> list[str]:
    from hftpc_bench.storage.run_dir import DirLock

    _held.append(DirLock(root / "b.json.lock", "the baseline"))
    return ["regress", "--update", "--baseline", "b.json", "-q", "-s", "servo_network"]


def _release(root: Path, p) -> str:
    while _held:
        _held.pop().release()
    return ""


CASES = [
    # data loss
    Case("run --out . over the user's files", _user_files, names=".", check=_user_files_kept),
    Case("run --out . --force over the user's files",
         lambda r: _user_files(r) + ["--force"], names=".", check=_user_files_kept),
    Case("--force keeps files no run wrote", _force_keeps_user_file, check=_force_kept),
    Case("plugin step calls sys.exit(0)", _plugin_run("exit"), check=_exit_recorded),
    Case("plugin step raises KeyboardInterrupt", _plugin_run("keyboard"), run_dir="o",
         check=_interrupted),
    # writes outside the output directory
    Case("test set name x/../../../escaped_suite",
         lambda r: ["suite", _set(r, name="x/../../../escaped_suite"), "-q"], names="set.yaml"),
    Case("suite figures/ is a symbolic link", _suite_figures_link, names="figures"),
    Case("run --out ''", lambda r: ["run", w(r, "s.yaml", tiny()), "--out", "", "-q"],
         names="--out"),
    # crash, hang, resources
    Case("generate: 10000 problems of n = 200", _generate, names="set.yaml", timeout=60),
    Case("a sweep axis of 200000 values", _long_axis, names="sw.yaml", timeout=240),
    Case("plugin step hangs, --max-wall 2", _plugin_run("sleep", "--max-wall", "2"),
         timeout=60, check=_timeout_recorded),
    # wrong exit code or unclear message
    Case("non-UTF-8 suite problem file",
         lambda r: ["suite", _set(r, problem=b"\xff\xfe name: x\n"), "-q"], names="p.yaml"),
    Case("suite --out FILE", lambda r: (w(r, "f", "x"), ["suite", _set(r), "--out", "f",
                                                        "-q"])[1], names="f"),
    Case("a 300-character --out", lambda r: ["run", w(r, "s.yaml", tiny()), "--out", "o" * 300,
                                             "-q"], names="--out"),
    Case("a name of 100 emoji", lambda r: ["run", w(r, "s.yaml", tiny(name="\U0001F600" * 100)),
                                           "-q"], names="name"),
    Case("a 7 MB description", lambda r: ["run", w(r, "s.yaml", tiny(
        "description: " + "x" * 7_000_000 + "\n")), "-q"], check=_short_output),
    Case("a 30 MB suite problem", lambda r: ["suite", _set(r, problem=tiny(
        "description: " + "x" * 30_000_000 + "\n")), "-q"], names="p.yaml", check=_short_output),
    Case("--plugin DIR", lambda r: (os.mkdir(r / "pd"), ["list", "--plugin", "pd"])[1],
         names="pd"),
    Case("--plugin /dev/null", lambda r: ["list", "--plugin", "/dev/null"], names="/dev/null"),
    Case("plugin calls sys.exit(3) at import",
         lambda r: (_env("import"), ["list"])[1], names="hostile_plugin.py"),
    Case("plugin prints to stdout with --json", _plugin_run("print", "--json"),
         check=_json_stdout),
    Case("measurement_cov: 1e300", lambda r: ["validate", w(r, "s.yaml", tiny(
        "observer: {measurement_cov: 1.0e300}\n"))], names="observer.measurement_cov"),
    Case("YAML merge key <<", lambda r: ["validate", w(r, "s.yaml", tiny(
        "labels: &l {}\nmetrics:\n  <<: *l\n"))], names="merge keys"),
    Case("u_max: [-1e400]", lambda r: ["validate", w(r, "s.yaml", tiny().replace(
        "{u_max: [5.0]}", "{u_max: [-1.0e400]}"))], names="model.bounds.u_max"),
    Case("measurement_std: -1", lambda r: ["validate", w(r, "s.yaml", tiny(
        "noise: {measurement_std: -1}\n"))], names="noise.measurement_std"),
    Case("a symbolic-link loop as --out", lambda r: (os.symlink("loop", r / "loop"), [
        "run", w(r, "s.yaml", tiny()), "--out", "loop", "-q"])[1], names="loop"),
    Case("11 of 12 steps failed", _plugin_run("fail"), check=_fail_not_ok),
    Case("Ts: 5e-324", lambda r: ["validate", w(r, "s.yaml", tiny().replace(
        "Ts: 0.1", "Ts: 5.0e-324"))], names="'Ts'"),
    Case("a sine at exactly Nyquist", lambda r: ["validate", w(r, "s.yaml", tiny(
        "reference: {kind: sine, amplitude: 1.0, frequency: 5.0}\n"))],
        names="reference.frequency"),
    Case("a step at t = -5", lambda r: ["validate", w(r, "s.yaml", tiny(
        "reference: {kind: step, value: 1.0, time: -5}\n"))], names="reference.time"),
    Case("plugin reports a negative solve time", _plugin_run("negative"),
         check=_negative_invalid),
    Case("regress --update while the baseline is locked", _held_baseline_lock,
         names="b.json", check=_release),
]


def _descendants(pid: int) -> set[int]:
    """Every process below `pid` (from /proc: parent links)."""
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def orphans_case(base: Path) -> tuple[str, str]:
    """SIGKILL of `sweep` while its workers run: every process it started is gone soon."""
    import tempfile

    if not Path("/proc").is_dir():
        return "", "skipped (no /proc)"
    work = Path(tempfile.mkdtemp(dir=base))
    w(work, "base.yaml", tiny(steps=3000))
    w(work, "sw.yaml", "name: sw\nbase: base.yaml\ncontrollers: [qp-mpc]\naxes:\n  - key: seed\n"
                       "    values: [1, 2, 3, 4]\n")
    env = {**os.environ, "MPLBACKEND": "Agg", "SLOW_QP_MPC_S": "0.01",
           "HFTPC_BENCH_PLUGINS": str(Path(__file__).resolve().parent.parent / "tests"
                                      / "plugins" / "slow_qp_mpc.py")}
    p = subprocess.Popen(cli("sweep", "sw.yaml", "--workers", "2", "-q", "--out", "s"),
                         cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         env=env)
    seen: set[int] = set()
    deadline = time.time() + 90
    while time.time() < deadline and len(seen) < 3:  # the forkserver and two workers
        seen |= _descendants(p.pid)
        time.sleep(0.5)
    time.sleep(1.0)
    seen |= _descendants(p.pid)
    p.send_signal(signal.SIGKILL)
    p.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(q) for q in seen):
        time.sleep(0.5)
    left = sorted(q for q in seen if _alive(q))
    for q in left:  # the case's own leftovers: end them, by pid
        try:
            os.kill(q, signal.SIGKILL)
        except OSError:
            pass
    if len(seen) < 2:
        return "setup failed", f"only {len(seen)} child process(es) seen"
    return ("orphans", f"{len(left)} of {len(seen)} left: {left}") if left else (
        "", f"{len(seen)} child processes, none left 15 s after SIGKILL of the parent")


API_SCRIPT = r"""
import dataclasses, math, sys
from hftpc_bench import api
from hftpc_bench.errors import InputError
sc = api.load(sys.argv[1])
cases = [("scenario", dict(scenario=None)), ("scenario", dict(scenario={})),
         ("scenario", dict(scenario=b"s.yaml")), ("seed", dict(seed="x")),
         ("steps", dict(steps=math.nan)), ("steps", dict(steps=2.5)),
         ("steps", dict(steps=True)), ("steps", dict(steps="5")),
         ("controllers", dict(controllers="qp-mpc")), ("controllers", dict(controllers=[])),
         ("scenario.Ts", dict(scenario=dataclasses.replace(sc, Ts=-1))),
         ("steps", dict(steps=10**9)), ("out", dict(out=""))]
bad = []
for key, kw in cases:
    kw.setdefault("scenario", sc)
    try:
        api.run(**kw)
        bad.append(f"{kw} accepted")
    except InputError as exc:
        if f"'{key}'" not in str(exc):
            bad.append(f"{key}: {exc}")
    except Exception as exc:
        bad.append(f"{key}: raw {type(exc).__name__}: {exc}")
print("; ".join(bad) if bad else f"all {len(cases)} refused with InputError naming the argument")
"""


def api_case(base: Path) -> tuple[str, str]:
    """api.run with wrong arguments: InputError naming each one."""
    import tempfile

    work = Path(tempfile.mkdtemp(dir=base))
    w(work, "s.yaml", tiny())
    p = run_cli([sys.executable, "-c", API_SCRIPT, "s.yaml"], work, 120)
    out = (p.stdout + p.stderr).strip()
    if p.returncode != 0 or not out.startswith("all "):
        return "not refused", out[-300:]
    return "", out


def sigterm_case(base: Path) -> tuple[str, str]:
    """SIGTERM early in `run` (while it starts): exit 3 with one 'error:' line."""
    import tempfile

    work = Path(tempfile.mkdtemp(dir=base))
    w(work, "s.yaml", tiny(steps=300))
    p = subprocess.Popen(cli("run", "s.yaml", "--out", "o", "-q", "--no-plots"), cwd=work,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    m = work / "o" / "manifest.json"
    if m.exists() and json.loads(m.read_text())["status"] in ("running", "complete"):
        return "manifest", json.loads(m.read_text())["status"]
    if p.returncode != 3 or "error: interrupted" not in err or "Traceback" in out + err:
        return f"exit {p.returncode}", (out + err).strip()[:200]
    return "", f"exit 3: {err.strip()[:150]}"


def suite_race_case(base: Path) -> tuple[str, str]:
    """Two suites into one --out at once: one runs, the other exits 2 naming the lock."""
    import tempfile

    work = Path(tempfile.mkdtemp(dir=base))
    _set(work)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    procs = []
    for _ in range(2):
        procs.append(subprocess.Popen(cli("suite", "set.yaml", "--out", "o", "--workers", "1",
                                          "-q", "--no-plots"), cwd=work, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, env=env))
        time.sleep(0.5)
    outs = [p.communicate(timeout=240) for p in procs]
    rcs = sorted(p.returncode for p in procs)
    text = " ".join(o + e for o, e in outs)
    if "Traceback" in text or rcs != [0, 2] or "being written by another process" not in text:
        return f"exit codes {rcs}", text[:200]
    return "", f"exit codes {rcs}"


def disk_full_case(base: Path) -> tuple[str, str]:
    """Results that fail to write (a full disk, simulated in process) after rows were flushed:
    `report` rebuilds the run from steps.partial/ (status incomplete, the steps it has)."""
    import errno
    import tempfile

    from hftpc_bench.loop import closed_loop
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies import run as runner

    work = Path(tempfile.mkdtemp(dir=base))
    sc = load_scenario(work / w(work, "s.yaml", tiny(steps=40)))
    import pandas as pd

    real = pd.DataFrame.to_parquet

    def full(df, path, *args, **kwargs):  # the disk fills up as steps.parquet is written
        if Path(path).name.startswith(".steps.parquet"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(df, path, *args, **kwargs)

    saved = closed_loop.FLUSH_STEPS, closed_loop.FLUSH_MIN_SECONDS
    closed_loop.FLUSH_STEPS, closed_loop.FLUSH_MIN_SECONDS = 10, 0.0
    pd.DataFrame.to_parquet = full
    try:
        runner.run_scenario(sc, ["qp-mpc"], out=work / "o", plots=False)
        return "setup failed", "the simulated full disk did not fail the run"
    except OSError as exc:
        if "steps.parquet" not in str(exc):
            return "unnamed", f"the write error names no file: {exc}"
    finally:
        pd.DataFrame.to_parquet = real
        closed_loop.FLUSH_STEPS, closed_loop.FLUSH_MIN_SECONDS = saved
    p = run_cli(cli("report", "o", "--no-plots"), work, 120)
    m = json.loads((work / "o/manifest.json").read_text())
    s = work / "o/summary.json"
    if p.returncode != 0 or m["status"] != "incomplete" or not s.exists():
        return "not rebuilt", f"exit {p.returncode}: {(p.stdout + p.stderr).strip()[:200]}"
    steps = json.loads(s.read_text())["controllers"]["qp-mpc"]["steps_run"]
    return ("", f"rebuilt {steps} flushed steps, manifest 'incomplete'") if steps >= 30 else (
        "steps lost", f"{steps} steps rebuilt of 40 (flushed every 10)")


FUNCTIONS = [("SIGKILL of sweep leaves no orphan workers", orphans_case),
             ("api.run with wrong arguments", api_case),
             ("SIGTERM early in run", sigterm_case),
             ("two suites into one --out", suite_race_case),
             ("results fail to write, then report", disk_full_case)]
