"""`make bench`: controller timing on the seed scenarios, baselines, growth, in one run.

    python -m benchmarks.run --out results/bench            # ~5 min on a 2-core machine
    python -m benchmarks.run --out results/bench --quick    # ~1 min: shorter runs, fewer backends

Writes report.md, bench.json and PNG figures into --out. Everything compared in the report is
measured in this one invocation (same machine state), BLAS pinned to one thread as the
runner does. What is measured:

* per seed scenario and controller (hftpc, hftpc-offline, qp-mpc with every installed QP
  backend): the controller step time (perf_counter around `controller.step`, as the closed
  loop records it) and the solver's own time, median / p95 / p99 / max without the first
  (warm-up) step, both over the steps that called a solver (the headline; hftpc skips the
  solve at its target), plus the step time over every step and the counts (solver called,
  solved, at target, failed); the overhead ratio step / solver over the same steps; deadline
  misses (step > Ts); the runner's wall-time partition: harness = wall - design - controller
  step - observer/detector/mode selection - plant (incl. fault injection, sensing), its share
  of the wall time without the design time and per step, and the observer's share.
* hftpc against the baseline a user would write (benchmarks/naive.py: the cvxpy problem of
  the textbook LMIs rebuilt every step, with hftpc's data scaling and Clarabel settings),
  both replayed on the same recorded step contexts of an hftpc run, alternating; the ratio
  and the gamma check over the steps both solved (with their count), the failures of
  either listed separately.
* hftpc against qp-mpc per backend (ratio of median step times over the solver steps).
* growth with n, L, d_max (augmented vs L-K) and N on generated systems (benchmarks/growth.py)
  with fitted log-log exponents.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEED = ("servo_network", "switched_process", "fuzzy_pendulum", "hybrid_arm")
QP_BACKENDS = ("daqp", "quadprog", "osqp", "piqp", "proxqp", "clarabel", "highs")
QUICK_STEPS = {"servo_network": 100, "switched_process": 180, "fuzzy_pendulum": 200,
               "hybrid_arm": 150}
QUICK_BACKENDS = ("daqp", "quadprog", "osqp")
TARGETS = {"overhead": 1.25, "naive_speedup": 8.0, "offline_vs_qp": 2.0, "qp_overhead": 2.0,
           "harness_share": 0.10, "seed_total_s": 60.0}


def log(msg: str) -> None:
    print(msg, flush=True)


# ----------------------------------------------------------------------------------------
# statistics
# ----------------------------------------------------------------------------------------


def _q(a: np.ndarray) -> dict:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if not a.size:
        return {"median": None, "p95": None, "p99": None, "max": None, "n": 0}
    return {"median": float(np.median(a)), "p95": float(np.quantile(a, 0.95)),
            "p99": float(np.quantile(a, 0.99)), "max": float(np.max(a)), "n": int(a.size)}


def timing_of(run, Ts: float) -> dict:
    """Timing figures of one ControllerRun over the step sets of metrics.step_set_timing:
    step and solver times over the solver steps (headline), step time over every timed
    step, the counts; the warm-up row excluded."""
    from hftpc_bench.evaluation.metrics import cpu_explained_misses, step_set_timing

    df = run.frame()
    warm = df["warmup"].to_numpy(bool) if "warmup" in df else np.arange(len(df)) == 0
    step_all = df["step_ms"].to_numpy(float)
    solve_all = df["solve_ms"].to_numpy(float)
    t = step_set_timing(solve_all, step_all, statuses=df["status"].astype(str).tolist(),
                        failed=df["failed"].to_numpy(bool), warmup=warm, Ts=Ts)
    called = np.isfinite(solve_all) & ~warm
    st, so = step_all[called], solve_all[called]
    cpu = df["step_cpu_ms"].to_numpy(float)
    out = {"steps": int(np.count_nonzero(~warm)), "step_set": t["step_set"],
           "step_ms": _q(st), "solve_ms": _q(so), "step_ms_all_steps": _q(step_all[~warm]),
           "step_cpu_ms": _q(cpu[called]),
           "deadline_misses_cpu_within_ts": cpu_explained_misses(step_all[~warm],
                                                                 cpu[~warm], Ts),
           "counts": t["counts"], "solved_steps": t["counts"]["solver_called"],
           "deadline_misses": t["deadline_misses"],
           "status_counts": {str(k): int(v) for k, v in
                             df[~warm]["status"].value_counts().items()}}
    if called.any():
        out["overhead_median"] = float(np.median(st) / np.median(so))
        out["overhead_total"] = float(st.sum() / so.sum())
    else:
        out["overhead_median"] = out["overhead_total"] = None
    if "certified" in df and df["certified"].notna().any():
        out["certified_share"] = float(np.nanmean(df["certified"].to_numpy(float)))
    if "solver_status" in df:
        words = df["solver_status"].dropna().astype(str)
        out["solver_status_counts"] = {k: int(v) for k, v in words.value_counts().items()}
    # the runner's partition: total = design + controller + observer + plant + harness;
    # harness_share = harness / (total - design), observer_share likewise
    from hftpc_bench.studies.run import wall_partition

    out["wall"] = wall_partition(run)
    out["run_status"] = run.status
    out["message"] = run.message
    return out


# ----------------------------------------------------------------------------------------
# seed scenarios
# ----------------------------------------------------------------------------------------


def bench_scenario(name: str, steps: int | None, backends: list[str], work: Path) -> dict:
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.model.records import with_settings
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies.run import run_scenario, single_threaded_blas

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    if steps is not None:
        sc = replace(sc, steps=min(int(steps), sc.steps))
    qp = sc.settings_of("qp-mpc")
    res: dict = {"Ts": sc.Ts, "steps": sc.steps, "default_qp": qp.qp_solver,
                 "horizon": qp.horizon, "delay_method": sc.settings_of("hftpc").delay_method,
                 "controllers": {}}
    t0 = time.perf_counter()
    out = run_scenario(sc, ["hftpc", "hftpc-offline", "qp-mpc"], out=work / name, plots=False,
                       force=True, argv=["benchmarks.run"])
    res["run_wall_s"] = time.perf_counter() - t0
    for run in out.runs:
        key = run.controller if run.controller != "qp-mpc" else f"qp-mpc/{qp.qp_solver}"
        t = timing_of(run, sc.Ts)
        s = out.summary["controllers"][run.controller]
        t["runner_wall"] = s.get("wall")
        t["metrics"] = {k: s.get("metrics", {}).get(k) for k in
                        ("convergence_time_s", "convergence_time_faulty_s", "iae",
                         "max_violation")}
        t["design"] = {k: (run.describe or {}).get(k) for k in
                       ("delay_method", "backend", "operation", "design_gamma", "build_s",
                        "table_source", "n_ellipsoids", "condition14_holds")}
        res["controllers"][key] = t
        if not t["steps"]:  # e.g. a design that failed: no step ran, so no times to show
            log(f"  {name:17s} {key:22s} {t['run_status']}: no step ran "
                f"({(t.get('message') or '')[:160]})")
            continue
        log(f"  {name:17s} {key:22s} step med {t['step_ms']['median'] or 0:8.3f} ms  p99 "
            f"{t['step_ms']['p99'] or 0:8.3f}  solve med {t['solve_ms']['median'] or 0:8.3f}"
            f"  overhead {t['overhead_median'] or float('nan'):5.2f}  misses "
            f"{t['deadline_misses']}/{t['steps']}  harness {t['wall']['harness_share']:.3f}"
            f"  observer {t['wall']['observer_share']:.3f}")
    with single_threaded_blas():
        for b in backends:
            if b == qp.qp_solver:
                continue
            v = with_settings(sc, "qp-mpc", qp_solver=b)
            run = simulate_controller(v, "qp-mpc")
            t = timing_of(run, sc.Ts)
            res["controllers"][f"qp-mpc/{b}"] = t
            log(f"  {name:17s} {'qp-mpc/' + b:22s} step med {t['step_ms']['median'] or 0:8.3f}"
                f" ms  p99 {t['step_ms']['p99'] or 0:8.3f}  solve med "
                f"{t['solve_ms']['median'] or 0:8.3f}  overhead "
                f"{t['overhead_median'] or float('nan'):5.2f}")
    return res


# ----------------------------------------------------------------------------------------
# hftpc against the naive baseline, on replayed contexts
# ----------------------------------------------------------------------------------------

_RECORDED: list = []


def _recorder(sc):
    from hftpc_bench.controllers.hftpc.online import HFTPC

    ctrl = HFTPC(sc)
    real = ctrl.step

    def step(ctx):
        _RECORDED.append(ctx)
        return real(ctx)

    ctrl.step = step
    return ctrl


def noise_probe(n: int = 600) -> dict:
    """A fixed CPU workload (~0.5 ms: eigenvalues of one 60 x 60 matrix, 3 times) timed n
    times: its p99 / median shows how much this machine stretches an unchanged computation
    at the moment (other processes, frequency changes)."""
    from hftpc_bench.studies.run import single_threaded_blas

    rng = np.random.default_rng(0)
    M = rng.standard_normal((60, 60))
    M = M + M.T
    ts = np.empty(n)
    with single_threaded_blas():
        for i in range(n):
            t = time.perf_counter()
            for _ in range(3):
                np.linalg.eigvalsh(M)
            ts[i] = 1e3 * (time.perf_counter() - t)
    q = _q(ts)
    q["p99_over_median"] = q["p99"] / q["median"]
    return q


def bench_replay(name: str, n_naive: int, steps: int | None) -> tuple[dict, dict]:
    """Record the step contexts of an hftpc run, then (1) step a fresh hftpc through all of
    them timing wall and thread CPU time, (2) step hftpc and the naive baseline alternately
    through the first n_naive of them."""
    from benchmarks.naive import NaiveHFTPC
    from hftpc_bench.controllers.hftpc.online import HFTPC
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies.run import single_threaded_blas

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    _RECORDED.clear()
    with single_threaded_blas():
        simulate_controller(sc, "hftpc", steps=steps, controller=_recorder(sc))
        contexts = list(_RECORDED)
        # (1) wall and CPU time of every step, replayed
        ctrl = HFTPC(sc)
        wall, cpu, solved, parts = [], [], [], []
        for ctx in contexts:
            c0, t0 = time.thread_time(), time.perf_counter()
            r = ctrl.step(ctx)
            wall.append(1e3 * (time.perf_counter() - t0))
            cpu.append(1e3 * (time.thread_time() - c0))
            solved.append(bool(np.isfinite(r.solve_time_s) and r.solve_time_s > 0))
            if solved[-1]:  # step, solver, certificate (ms)
                parts.append((wall[-1], 1e3 * r.solve_time_s,
                              1e3 * float(r.info.get("certify_s", np.nan))))
        wall_a, cpu_a = np.array(wall[1:]), np.array(cpu[1:])
        Ts_ms = sc.Ts * 1e3
        cpu_out = {"steps": int(wall_a.size), "wall_ms": _q(wall_a), "cpu_ms": _q(cpu_a),
                   "misses_wall": int(np.sum(wall_a > Ts_ms)),
                   "misses_cpu": int(np.sum(cpu_a > Ts_ms))}
        if len(parts) > 1:  # where a solved step's time goes (first step dropped)
            P = np.array(parts[1:])
            st, so, ce = (float(np.median(P[:, i])) for i in range(3))
            cpu_out["breakdown"] = {
                "solved_steps": int(len(P)), "step_ms": st, "solver_ms": so,
                "certificate_ms": ce, "rest_ms": float(np.median(P[:, 0] - P[:, 1] - P[:, 2])),
                "overhead": st / so,
                "overhead_without_certificate": float(np.median(P[:, 0] - P[:, 2])) / so}
        # (1b) the noise floor: one solved step of median length, stepped again and again
        # (same data, same work): the spread of its times is the machine's alone
        idx = [i for i in range(1, len(contexts)) if solved[i]]
        if idx:
            times = np.array([wall[i] for i in idx])
            pick = idx[int(np.argsort(times)[len(times) // 2])]
            reps = int(min(300, max(50, 3000.0 / max(wall[pick], 1e-3))))
            same = np.empty(reps)
            for j in range(reps):
                t0 = time.perf_counter()
                ctrl.step(contexts[pick])
                same[j] = 1e3 * (time.perf_counter() - t0)
            q = _q(same)
            cpu_out["same_step"] = {"k": int(pick), "repeats": reps, "ms": q,
                                    "p99_over_median": q["p99"] / q["median"],
                                    "misses": int(np.sum(same > Ts_ms))}
        log(f"  {name:17s} replay of {wall_a.size} hftpc steps: wall p99 "
            f"{cpu_out['wall_ms']['p99']:.2f} ms, thread CPU p99 {cpu_out['cpu_ms']['p99']:.2f}"
            f" ms (Ts {Ts_ms:g}); misses wall {cpu_out['misses_wall']}, CPU "
            f"{cpu_out['misses_cpu']}")
        # (2) hftpc and the naive baseline on the same contexts
        t0 = time.perf_counter()
        naive = NaiveHFTPC(sc)
        naive_design = time.perf_counter() - t0
        fast = HFTPC(sc)
        rows = []
        for ctx in contexts[:n_naive + 1]:
            pair = {}
            for label, c in (("hftpc", fast), ("naive", naive)):
                t = time.perf_counter()
                r = c.step(ctx)
                pair[label] = (1e3 * (time.perf_counter() - t), r)
            rows.append(pair)
    rows = rows[1:]  # the first step of each is a first solve
    out = naive_comparison(rows)
    out["naive_design_s"] = naive_design
    ratio = out["ratio_median"]
    log(f"  {name:17s} naive {out['naive_step_ms']['median'] or 0:9.2f} ms vs hftpc "
        f"{out['hftpc_step_ms']['median'] or 0:7.2f} ms per step over the {out['common_steps']}"
        f" steps both solved: x{ratio if ratio is not None else float('nan'):.1f} (gamma "
        f"agree to {out['gamma_rel_diff_max']}; naive failed {out['naive_failed']}, hftpc "
        f"failed {out['hftpc_failed']} of {out['steps']})")
    return out, cpu_out


def _solved(r) -> bool:
    """A step that called the solver and used its fresh, certified solution."""
    return bool(not r.failed and np.isfinite(r.solve_time_s) and np.isfinite(r.gamma))


def naive_comparison(rows: list[dict]) -> dict:
    """hftpc against the naive baseline over the steps BOTH solved (the ratio, the gamma
    agreement), with the steps either failed listed separately (timing a failure would
    compare against a different amount of work)."""
    both = [p for p in rows if _solved(p["hftpc"][1]) and _solved(p["naive"][1])]
    h = np.array([p["hftpc"][0] for p in both])
    nv = np.array([p["naive"][0] for p in both])
    g_rel = [abs(p["hftpc"][1].gamma - p["naive"][1].gamma) / abs(p["hftpc"][1].gamma)
             for p in both if p["hftpc"][1].gamma]
    ns = [p["naive"][1].status for p in rows]
    naive_failed = [i + 1 for i, p in enumerate(rows)
                    if _solved(p["hftpc"][1]) and not _solved(p["naive"][1])]
    hftpc_failed = [i + 1 for i, p in enumerate(rows)
                    if _solved(p["naive"][1]) and not _solved(p["hftpc"][1])]
    return {"steps": len(rows), "common_steps": len(both),
            "hftpc_step_ms": _q(h), "naive_step_ms": _q(nv),
            "ratio_median": float(np.median(nv) / np.median(h)) if len(both) else None,
            "gamma_rel_diff_max": float(max(g_rel)) if g_rel else None,
            "gamma_agree_1e-3": bool(g_rel and max(g_rel) <= 1e-3),
            "naive_failed": len(naive_failed), "naive_failed_steps": naive_failed[:50],
            "hftpc_failed": len(hftpc_failed), "hftpc_failed_steps": hftpc_failed[:50],
            "naive_status_counts": {s: ns.count(s) for s in sorted(set(ns))}}


def bench_deadline(name: str, steps: int | None, fraction: float = 0.8) -> dict:
    """hftpc with a solve budget per step (`time_limit_s` = fraction * Ts): the real-time
    variant. Its results depend on the machine's speed (never used by a shipped scenario);
    the report counts the steps that ran out of time and kept the previous gain."""

    from hftpc_bench.evaluation.metrics import iae
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.model.records import with_settings
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies.run import single_threaded_blas

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    limit = fraction * sc.Ts
    sc = with_settings(sc, "hftpc", time_limit_s=limit)
    with single_threaded_blas():
        run = simulate_controller(sc, "hftpc", steps=steps)
    t = timing_of(run, sc.Ts)
    df = run.frame()
    words = df["solver_status"].astype(str)
    out_of_time = int(np.sum(words.str.contains("user_limit").to_numpy()))
    e = (df["ytrue_0"] - df["r_0"]).to_numpy(float)
    res = {"time_limit_s": limit, "fraction": fraction, "timing": t,
           "out_of_time_steps": out_of_time, "iae": iae(e, sc.Ts)}
    log(f"  {name:17s} time_limit_s {limit * 1e3:.0f} ms: step p99 "
        f"{t['step_ms']['p99'] or 0:.2f} ms, max {t['step_ms']['max'] or 0:.2f} ms, misses "
        f"{t['deadline_misses']}/{t['steps']}, out of time {out_of_time}")
    return res


# ----------------------------------------------------------------------------------------
# report
# ----------------------------------------------------------------------------------------


def _f(v, d=2) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "—"
    if isinstance(v, float):
        return f"{v:.{d}f}"
    return str(v)


def targets(bench: dict) -> list[tuple[str, str, str, bool | None]]:
    """(target, scenario, measured, met) rows."""
    rows = []
    for name, s in bench["scenarios"].items():
        c = s["controllers"]
        h = c.get("hftpc", {})
        ov = h.get("overhead_median")
        rows.append(("hftpc step / solver time <= 1.25 (median, solved steps)", name,
                     _f(ov), None if ov is None else ov <= TARGETS["overhead"]))
        nv = bench["naive"].get(name, {}).get("ratio_median")
        rows.append(("hftpc >= 8x faster than the rebuilt-every-step baseline (steps both "
                     "solved)", name,
                     _f(nv, 1), None if nv is None else nv >= TARGETS["naive_speedup"]))
        p99 = (h.get("step_ms") or {}).get("p99")
        rows.append((f"hftpc p99 step < Ts = {s['Ts'] * 1e3:g} ms", name, _f(p99),
                     None if p99 is None else p99 < s["Ts"] * 1e3))
        off = (c.get("hftpc-offline", {}).get("step_ms") or {}).get("median")
        qp = (c.get("qp-mpc/daqp", {}).get("step_ms") or {}).get("median")
        ratio = off / qp if off and qp else None
        rows.append(("hftpc-offline step <= 2x qp-mpc (DAQP) step (medians)", name,
                     _f(ratio), None if ratio is None else ratio <= TARGETS["offline_vs_qp"]))
        qo = c.get("qp-mpc/daqp", {}).get("overhead_median")
        rows.append((f"qp-mpc DAQP step / solver <= 2 (N = {s['horizon']})", name, _f(qo),
                     None if qo is None else qo <= TARGETS["qp_overhead"]))
        for key in ("hftpc", "hftpc-offline", "qp-mpc/daqp"):
            w = (c.get(key) or {}).get("wall")
            if w and not (c.get(key) or {}).get("steps"):  # design failed: no loop to share
                rows.append((f"harness share <= 10 % of the wall time without design ({key})",
                             name, "— (no closed loop: design failed)", None))
            elif w:
                share = w["harness_share"]
                rows.append((f"harness share <= 10 % of the wall time without design ({key})",
                             name, f"{100 * share:.1f} % ({w['harness_ms_per_step']:.4f} ms/step;"
                             f" observer {100 * w['observer_share']:.1f} %)",
                             share <= TARGETS["harness_share"]))
    tot = bench.get("seed_runs_wall_s")
    rows.append(("four seed scenarios, hftpc + hftpc-offline + qp-mpc, <= 60 s", "all",
                 _f(tot, 1) + " s", None if tot is None else tot <= TARGETS["seed_total_s"]))
    return rows


def write_report(bench: dict, out: Path, figures: list[str]) -> None:
    env = bench["environment"]
    L = ["# hftpc-bench timing benchmark", "",
         f"Generated {bench['finished']} by `{bench['command']}` in {bench['total_s']:.0f} s "
         f"({'quick' if bench['quick'] else 'full'} mode).", "",
         f"Machine: {env.get('cpu_model')}, {env.get('cpu_count')} cores, "
         f"{env.get('platform')}; Python {env.get('python')}; BLAS pinned to 1 thread. "
         "Versions: " + ", ".join(f"{k} {v}" for k, v in (env.get("versions") or {}).items()
                                  if v) + ".", "",
         "All figures below come from this one run. Times are per controller step "
         "(perf_counter around `controller.step` in the closed loop) and the solver's own "
         "time inside it, over the steps that called a solver (hftpc skips the solve at "
         "its target: `at_target`), the warm-up row (each controller's first step) "
         "excluded; every median and percentile is over the n shown. The machine is shared: single "
         "steps can be stretched by other processes, which shows in p99/max more than in "
         "medians; compare medians and the ratios measured here. `CPU` columns: the step's "
         "own thread CPU time (time.thread_time around the same call), which waiting for a "
         "core does not inflate; the hftpc / qp-mpc ratios are by CPU time, wall beside.", ""]
    load = bench.get("load") or {}
    if load:
        from hftpc_bench.evaluation.machine_load import BUSY_RULE, busy_reasons

        avg = [(load.get(f"loadavg_{w}") or [None])[0] for w in ("start", "end")]
        L += [f"Machine load: 1-minute load average {_f(avg[0])} at the start, {_f(avg[1])} at "
              f"the end, on {load.get('cpu_count')} cores; process CPU share "
              f"{_f(load.get('cpu_share'))} (process CPU time / wall time)."
              + (f" **Warning: the machine was busy** ({'; '.join(busy_reasons(load))}; "
                 f"rule: {BUSY_RULE}): read the CPU columns." if busy_reasons(load) else ""),
              ""]
    L += ["## Targets", "", "| target | scenario | measured | met |", "|---|---|---|---|"]
    for t, sc, v, ok in targets(bench):
        L.append(f"| {t} | {sc} | {v} | {'yes' if ok else ('no' if ok is False else '—')} |")
    L += ["", "## Per scenario and controller", "",
          "Step and solver times over the solver steps (n = solver called, of the timed "
          "steps); `all steps` = the median step time over every timed step. Overhead = "
          "median step / median solver time over the solver steps. Misses: steps "
          "with step time > Ts. Harness share: the closed loop's wall time is partitioned as "
          "wall = design + controller step + observer/detector/mode selection + plant (incl. "
          "fault injection, sensing) + harness, i.e. harness = wall − design − controller "
          "step − observer/detector/mode selection − plant (incl. fault injection, sensing); "
          "the share is harness / (wall − design), in brackets the harness per step in ms. "
          "Observer share: observer/detector/mode selection / (wall − design).", ""]
    for name, s in bench["scenarios"].items():
        L += [f"### {name} (Ts = {s['Ts'] * 1e3:g} ms, {s['steps']} steps, hftpc delay method "
              f"{s['delay_method']})", "",
              "| controller | n (solver called / solved / at target / failed, of timed) "
              "| step median | p95 | p99 | max | solver median | p95 | p99 | max "
              "| step median, all steps | overhead | misses | harness share (wall − design − "
              "step − observer − plant; ms/step) | observer share | statuses "
              "| CPU median | CPU p99 | misses with CPU ≤ Ts |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for key, t in s["controllers"].items():
            st, so = t["step_ms"], t["solve_ms"]
            if not t["steps"]:
                L.append(f"| {key} | {t['run_status']}: {t.get('message', '')[:300]} |" +
                         " |" * 17)
                continue
            stat = ", ".join(f"{k} {v}" for k, v in t["status_counts"].items())
            k = t.get("counts") or {}
            n_txt = (f"{k.get('solver_called')} / {k.get('solved')} / {k.get('at_target')} / "
                     f"{k.get('failed')}, of {k.get('timed')}")
            L.append(f"| {key} | {n_txt} | {_f(st['median'], 3)} | {_f(st['p95'], 3)} | "
                     f"{_f(st['p99'], 3)}"
                     f" | {_f(st['max'], 3)} | {_f(so['median'], 3)} | {_f(so['p95'], 3)} | "
                     f"{_f(so['p99'], 3)} | {_f(so['max'], 3)} | "
                     f"{_f((t.get('step_ms_all_steps') or {}).get('median'), 3)} | "
                     f"{_f(t['overhead_median'])} | "
                     f"{t['deadline_misses']}/{t['steps']} | "
                     f"{100 * t['wall']['harness_share']:.1f} % "
                     f"({t['wall']['harness_ms_per_step']:.4f}) | "
                     f"{100 * t['wall']['observer_share']:.1f} % | {stat} | "
                     f"{_f((t.get('step_cpu_ms') or {}).get('median'), 3)} | "
                     f"{_f((t.get('step_cpu_ms') or {}).get('p99'), 3)} | "
                     f"{t.get('deadline_misses_cpu_within_ts', '—')} |")
        h = s["controllers"].get("hftpc", {})
        if h.get("solver_status_counts"):
            L.append("")
            L.append("hftpc solver statuses (the backend's own word per solve): " + ", ".join(
                f"{k} {v}" for k, v in h["solver_status_counts"].items()) + ".")
        L.append("")
    nb, na = bench.get("noise_before"), bench.get("noise_after")
    if nb and na:
        L += ["## Machine noise and the tail of the step times", "",
              "A fixed workload (eigenvalues of one 60 x 60 matrix, 3 times) timed 600 times "
              f"before the runs: median {nb['median']:.3f} ms, p99 {nb['p99']:.3f} ms "
              f"(x{nb['p99_over_median']:.2f}), max {nb['max']:.3f} ms; after them: median "
              f"{na['median']:.3f} ms, p99 {na['p99']:.3f} ms (x{na['p99_over_median']:.2f}), "
              f"max {na['max']:.3f} ms.", "",
              "Replay: the step contexts of an hftpc run recorded and stepped again by a fresh "
              "controller, timing each step by wall clock and by the thread's CPU time "
              "(`time.thread_time`, which does not count time the thread was not running).", "",
              "| scenario | steps | wall median | wall p99 | wall max | CPU median | CPU p99 | "
              "CPU max | misses (wall) | misses (CPU) |", "|---" * 10 + "|"]
        for name, r in (bench.get("replay") or {}).items():
            w, c = r["wall_ms"], r["cpu_ms"]
            L.append(f"| {name} | {r['steps']} | {_f(w['median'])} | {_f(w['p99'])} | "
                     f"{_f(w['max'])} | {_f(c['median'])} | {_f(c['p99'])} | {_f(c['max'])} | "
                     f"{r['misses_wall']} | {r['misses_cpu']} |")
        L += ["", "Where a solved hftpc step's time goes (the same replay; medians over the solved "
              "steps): the solver call, the numpy certificate of every solution (the standards "
              "require it before a gain is applied), and the rest (target, problem data, "
              "reading the solution back, the gain).", "",
              "| scenario | solved steps | step | solver | certificate | rest | overhead | "
              "overhead without the certificate |", "|---|---|---|---|---|---|---|---|"]
        for name, r in (bench.get("replay") or {}).items():
            b = r.get("breakdown")
            if b:
                L.append(f"| {name} | {b['solved_steps']} | {_f(b['step_ms'], 3)} | "
                         f"{_f(b['solver_ms'], 3)} | {_f(b['certificate_ms'], 3)} | "
                         f"{_f(b['rest_ms'], 3)} | {_f(b['overhead'])} | "
                         f"{_f(b['overhead_without_certificate'])} |")
        L += ["", "The same step again and again: one recorded step of median length (a solved "
              "one) stepped repeatedly by the same controller — the same data and the same "
              "work each time, so the spread of its times is the machine's alone. Where its "
              "p99 / median is as large as the run's, the run's tail is machine noise, not a "
              "slow step of the controller (a virtual machine's neighbours slow a running "
              "thread without descheduling it, so the thread CPU time above does not remove "
              "it either).", "",
              "| scenario | step k | repeats | median | p99 | max | p99 / median | misses |",
              "|---|---|---|---|---|---|---|---|"]
        for name, r in (bench.get("replay") or {}).items():
            ss = r.get("same_step")
            if ss:
                q = ss["ms"]
                L.append(f"| {name} | {ss['k']} | {ss['repeats']} | {_f(q['median'])} | "
                         f"{_f(q['p99'])} | {_f(q['max'])} | {_f(ss['p99_over_median'])} | "
                         f"{ss['misses']} |")
        L.append("")
    dl = bench.get("deadline")
    if dl:
        L += ["## hftpc with a step budget (`time_limit_s`)", "",
              "The real-time variant: the Clarabel solve of a step (and any fallback attempt) "
              "gets at most the budget; a step that runs out keeps the previous certified gain "
              "(`failed_kept_previous`, solver status `user_limit`). Results then depend on "
              "the machine's speed, so no shipped scenario uses it. IAE: tracked-output error "
              "of this run against the run without a budget above.", "",
              "| scenario | budget | step median | p99 | max | misses | out-of-time steps | "
              "IAE (budget) | IAE (none) |", "|---|---|---|---|---|---|---|---|---|"]
        for name, d in dl.items():
            st = d["timing"]["step_ms"]
            ref = ((bench["scenarios"].get(name, {}).get("controllers", {}).get("hftpc") or {})
                   .get("metrics") or {}).get("iae")
            L.append(f"| {name} | {d['time_limit_s'] * 1e3:.0f} ms | {_f(st['median'])} | "
                     f"{_f(st['p99'])} | {_f(st['max'])} | {d['timing']['deadline_misses']}/"
                     f"{d['timing']['steps']} | {d['out_of_time_steps']} | {_f(d['iae'], 6)} | "
                     f"{_f(ref, 6)} |")
        L.append("")
    L += ["## hftpc against the naive baseline (cvxpy problem rebuilt every step)", "",
          "Both controllers stepped alternately on the same recorded contexts of an hftpc run "
          "(first step dropped). Naive: the textbook LMIs built as a new cvxpy problem with "
          "constants every step (benchmarks/naive.py), in hftpc's scaled coordinates (DARE "
          "state scaling, norm of the state, gamma scale from its own previous solve) and "
          "with hftpc's Clarabel settings, through cvxpy's Clarabel interface; the rest "
          "(targets, certificate) is HFTPC's. Medians, the speed-up and the gamma check are "
          "over the steps BOTH solved (n); the steps only one of them solved are counted "
          "apart (`failed`: solved by the other, not by this one).", "",
          "| scenario | steps | both solved (n) | naive median (ms) | hftpc median (ms) | "
          "speed-up | max rel. gamma difference | gamma to 1e-3 | naive failed | hftpc failed "
          "| naive statuses |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in bench["naive"].items():
        L.append(f"| {name} | {r['steps']} | {r.get('common_steps')} | "
                 f"{_f(r['naive_step_ms']['median'])} | "
                 f"{_f(r['hftpc_step_ms']['median'], 3)} | {_f(r['ratio_median'], 1)} | "
                 f"{_f(r['gamma_rel_diff_max'], 6)} | "
                 f"{'yes' if r.get('gamma_agree_1e-3') else 'no'} | {r.get('naive_failed')} | "
                 f"{r.get('hftpc_failed')} | "
                 f"{', '.join(f'{k} {v}' for k, v in r['naive_status_counts'].items())} |")
    L += ["", "## hftpc against qp-mpc: the \"computation burden\" claim", "",
          "Ratio of median step times hftpc / qp-mpc, each over its own solver steps "
          "(> 1: hftpc is slower per solved step), by CPU time, the wall-time ratio in "
          "brackets.", "",
          "| scenario | " + " | ".join(bench["backends"]) + " |",
          "|---|" + "---|" * len(bench["backends"])]
    for name, s in bench["scenarios"].items():
        def med(key: str, what: str, s=s) -> float | None:
            return (s["controllers"].get(key, {}).get(what) or {}).get("median")

        cells = []
        for b in bench["backends"]:
            h, q = med("hftpc", "step_cpu_ms"), med(f"qp-mpc/{b}", "step_cpu_ms")
            hw, qw = med("hftpc", "step_ms"), med(f"qp-mpc/{b}", "step_ms")
            cells.append((_f(h / q, 1) if h and q else "—")
                         + (f" ({_f(hw / qw, 1)})" if hw and qw else ""))
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    g = bench.get("growth")
    if g:
        L += ["", "## Growth on generated systems", "",
              f"Seeded random stabilizable systems, {g['steps']} closed-loop steps each, "
              "median step time; exponent = slope of log(time) against log(x).", "",
              "| series | x | step median (ms) | exponent (step) | exponent (solver) |",
              "|---|---|---|---|---|"]
        for k, s in g["series"].items():
            xs = ", ".join(_f(float(x), 0) for x in s["x"])
            ts = ", ".join(_f(t, 3) for t in s["step_ms"])
            L.append(f"| {k} | {xs} | {ts} | {_f(s['exponent_step'])} | "
                     f"{_f(s['exponent_solve'])} |")
    if figures:
        L += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    (out / "report.md").write_text("\n".join(L) + "\n")


def plot_scenarios(bench: dict, traces: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hftpc_bench.reporting.canvas import log_ticks

    files = []
    for name, tr in traces.items():
        fig, ax = plt.subplots(figsize=(7, 3.4))
        for label, (t, y) in tr.items():
            ax.semilogy(t, y, lw=0.8, label=label)
        Ts = bench["scenarios"][name]["Ts"]
        ax.axhline(Ts * 1e3, color="k", ls="--", lw=1, label=f"Ts = {Ts * 1e3:g} ms")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("controller step (ms)")
        ax.set_title(name)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        f = f"steps_{name}.png"
        fig.savefig(out / f, dpi=110)
        plt.close(fig)
        files.append(f)
    # median step per controller and scenario
    fig, ax = plt.subplots(figsize=(8, 3.8))
    names = list(bench["scenarios"])
    keys = ["hftpc", "hftpc-offline"] + [f"qp-mpc/{b}" for b in bench["backends"]]
    w = 0.8 / len(keys)
    for i, k in enumerate(keys):
        ys = [(bench["scenarios"][n]["controllers"].get(k, {}).get("step_ms") or {}).get(
            "median") or np.nan for n in names]
        ax.bar(np.arange(len(names)) + i * w, ys, w, label=k)
    ax.set_yscale("log")
    log_ticks(ax, "y")
    ax.set_xticks(np.arange(len(names)) + 0.4 - w / 2)
    ax.set_xticklabels(names)
    ax.set_ylabel("median controller step (ms)")
    ax.legend(fontsize=6, ncol=3)
    ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "step_medians.png", dpi=110)
    plt.close(fig)
    return ["step_medians.png"] + files


# ----------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/bench")
    ap.add_argument("--quick", action="store_true", help="~1 min: shorter runs, fewer backends")
    ap.add_argument("--no-growth", action="store_true")
    ap.add_argument("--only", nargs="*", default=None, help="seed scenarios to run")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    os.environ.setdefault("MPLBACKEND", "Agg")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    from hftpc_bench.backends.qp import installed_qp_solvers
    from hftpc_bench.storage.environment import environment
    from hftpc_bench.storage.run_dir import utc_now

    have = set(installed_qp_solvers())
    backends = [b for b in (QUICK_BACKENDS if args.quick else QP_BACKENDS) if b in have]
    names = [n for n in SEED if not args.only or n in args.only]
    bench: dict = {"command": " ".join(["python -m benchmarks.run"] + (argv if argv is not None
                                                                        else sys.argv[1:])),
                   "started": utc_now(), "quick": bool(args.quick), "backends": backends,
                   "environment": environment(), "targets": TARGETS, "scenarios": {},
                   "naive": {}}
    traces: dict = {}
    from hftpc_bench.evaluation.machine_load import LoadProbe

    probe = LoadProbe.start()
    bench["noise_before"] = noise_probe()
    log(f"noise probe (fixed ~0.5 ms workload): median {bench['noise_before']['median']:.3f} ms,"
        f" p99 / median {bench['noise_before']['p99_over_median']:.2f}")
    with tempfile.TemporaryDirectory(prefix="hftpc-bench-") as tmp:
        work = Path(tmp)
        # a private table cache: hftpc-offline builds its table in this run (build_s shown)
        os.environ["HFTPC_BENCH_CACHE"] = str(work / "cache")
        log(f"seed scenarios ({', '.join(names)}); QP backends: {', '.join(backends)}")
        t_seed = 0.0
        for name in names:
            s = bench_scenario(name, QUICK_STEPS[name] if args.quick else None, backends, work)
            t_seed += s["run_wall_s"]
            bench["scenarios"][name] = s
            import pandas as pd

            df = pd.read_parquet(work / name / "steps.parquet")
            traces[name] = {c: (df[df.controller == c]["t"].to_numpy(),
                                df[df.controller == c]["step_ms"].to_numpy())
                            for c in ("hftpc", "hftpc-offline", "qp-mpc")}
        bench["seed_runs_wall_s"] = t_seed
        log(f"seed scenario runs (hftpc, hftpc-offline, qp-mpc/default): {t_seed:.1f} s")
        log("replayed hftpc steps (wall and CPU time) and the naive rebuilt-every-step "
            "baseline")
        bench["replay"] = {}
        for name in names:
            bench["naive"][name], bench["replay"][name] = bench_replay(
                name, 6 if args.quick else 20, QUICK_STEPS[name] if args.quick else None)
        log("hftpc with a step budget of 0.8 Ts (the scenarios with Ts below 50 ms)")
        bench["deadline"] = {}
        for name in names:
            Ts = bench["scenarios"][name]["Ts"]
            if Ts < 0.05:
                bench["deadline"][name] = bench_deadline(
                    name, QUICK_STEPS[name] if args.quick else None)
        bench["noise_after"] = noise_probe()
    figures = plot_scenarios(bench, traces, out)
    if not args.no_growth:
        from benchmarks.growth import plot_growth, run_growth

        log("growth on generated systems")
        bench["growth"] = run_growth(quick=args.quick, log=log)
        figures += plot_growth(bench["growth"], out)
        for k, s in bench["growth"]["series"].items():
            log(f"  exponent {k:30s} step {_f(s['exponent_step'])}  solver "
                f"{_f(s['exponent_solve'])}")
    bench["finished"] = utc_now()
    bench["load"] = probe.finish()
    bench["total_s"] = time.perf_counter() - t_all
    (out / "bench.json").write_text(json.dumps(bench, indent=1, default=str))
    write_report(bench, out, figures)
    log(f"wrote {out / 'report.md'} ({bench['total_s']:.0f} s)")
    for t, sc, v, ok in targets(bench):
        log(f"  [{'met' if ok else ('NOT met' if ok is False else '—')}] {t} / {sc}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
