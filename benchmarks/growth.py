"""How the per-step cost grows: hftpc and qp-mpc on generated systems, with fitted exponents.

Seeded random stabilizable systems (slightly unstable A, spectral radius 1.02, random B and
C = I so both controllers use the measured state; parametric vertices A_j = A + 0.05 E_j;
full delayed coupling Ad = 0.05 E). Each configuration runs the ordinary closed loop
(`simulate_controller`) for a few steps; the figure is the median controller step time
(and the solver's own time) without the first step. Sweeps:

* n, the state dimension (L = 2 vertices, no delay): hftpc, qp-mpc (N = 20, DAQP);
* L, the number of vertices (n = 3): hftpc (qp-mpc uses the nominal model, for reference);
* d_max (n = 2, L = 2): hftpc with the augmented state (up to d_max = 4) and with
  Lyapunov-Krasovskii, qp-mpc;
* N, the qp-mpc horizon (n = 4).

The growth exponent is the slope of a least-squares line through (log x, log t).

    python -m benchmarks.growth [--quick] [--out results/bench]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np


def _mat(M: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.10g}" for v in row) + "]" for row in M) + "]"


def random_system(n: int, L: int, d_max: int, seed: int) -> dict:
    """A (L vertices), B, Ad of a random stabilizable system (checked by the ctrb rank)."""
    from hftpc_bench.model.systems import ctrb_rank

    rng = np.random.default_rng(seed)
    for _ in range(100):
        A = rng.standard_normal((n, n))
        A *= 1.02 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-9)
        B = rng.standard_normal((n, 1))
        if ctrb_rank(A, B) == n:
            break
    verts = [A] + [A + 0.05 * rng.standard_normal((n, n)) for _ in range(L - 1)]
    Ad = 0.05 * rng.standard_normal((n, n)) if d_max else np.zeros((n, n))
    x0 = rng.standard_normal(n)
    return {"A": verts, "B": B, "Ad": Ad, "x0": 0.5 * x0 / np.linalg.norm(x0)}


def scenario_text(n: int, L: int, d_max: int, *, steps: int, method: str = "augmented",
                  horizon: int = 20, seed: int = 0) -> str:
    sysd = random_system(n, L, d_max, seed)
    A = sysd["A"]
    verts = "".join(f"\n        - {{A: {_mat(Av)}}}" for Av in A[1:])
    vertex_block = ("\n      vertices:\n        - {}" + verts) if L > 1 else ""
    delay_model = f"\n  delay: {{min: 1, max: {d_max}}}" if d_max else ""
    delay_plant = f"\ndelay: {{kind: random, range: [1, {d_max}]}}" if d_max else ""
    ad = f"\n      Ad: {_mat(sysd['Ad'])}" if d_max else ""
    x0 = "[" + ", ".join(f"{v:.10g}" for v in sysd["x0"]) + "]"
    return f"""
name: growth_n{n}_L{L}_d{d_max}
Ts: 0.1
steps: {steps}
seed: {seed}
model:
  time: discrete
  modes:
    - A: {_mat(A[0])}
      B: {_mat(sysd['B'])}
      C: {_mat(np.eye(n))}{ad}{vertex_block}{delay_model}
  weights: {{Q0: 1.0, R0: 1.0}}
  bounds: {{u_max: [20.0]}}
reference: {{kind: constant, value: 0.0}}{delay_plant}
initial: {{x0: {x0}, x0_hat: {x0}}}
observer: {{design: measured_state, estimate: none}}
controllers:
  run: [hftpc, qp-mpc]
  hftpc: {{fault_corners: false, compensate: false, delay_method: {method}}}
  qp-mpc: {{horizon: {horizon}, qp_solver: daqp}}
"""


def measure(text: str, controller: str) -> dict:
    """Median step / solve time (ms) of a short closed loop, without the first step."""
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.spec.scenario import load_scenario_text

    sc = load_scenario_text(text)
    t0 = time.perf_counter()
    run = simulate_controller(sc, controller)
    wall = time.perf_counter() - t0
    if run.steps_run < 3:
        return {"ok": False, "status": run.status, "message": run.message[:200]}
    df = run.frame().iloc[1:]
    solved = df[np.isfinite(df["solve_ms"])]
    d = run.describe or {}
    return {"ok": True, "status": run.status, "steps": int(len(df)),
            "step_ms": float(df["step_ms"].median()),
            "solve_ms": float(solved["solve_ms"].median()) if len(solved) else float("nan"),
            "certified_share": float(np.nanmean(df["certified"])) if controller == "hftpc"
            else None, "nz": _nz(d), "wall_s": wall}


def _nz(describe: dict) -> int | None:
    state = describe.get("delay_state", "")
    if "nz = " in state:
        try:
            return int(state.split("nz = ")[1].rstrip(")"))
        except ValueError:
            return None
    return None


def fit_exponent(xs: list[float], ts: list[float]) -> float | None:
    """Slope of the least-squares line through (log x, log t); None with < 2 points."""
    pts = [(x, t) for x, t in zip(xs, ts, strict=True) if x > 0 and t and np.isfinite(t)
           and t > 0]
    if len(pts) < 2:
        return None
    lx, lt = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(lx, lt, 1)[0])


SWEEPS_FULL = {"n": [2, 3, 4, 6, 8, 12], "L": [1, 2, 4, 8, 16], "d_max": [1, 2, 3, 4, 6],
               "N": [5, 10, 20, 40, 80]}
AUGMENTED_D_MAX = 4  # the augmented sweep stops here (n = 2: nz = 10, 8 vertex cones of order 20)
SWEEPS_QUICK = {"n": [2, 4, 8], "L": [1, 4, 16], "d_max": [1, 3, 6], "N": [10, 40, 80]}


def run_growth(quick: bool = False, steps: int | None = None, log=print) -> dict:
    from threadpoolctl import threadpool_limits

    sweeps = SWEEPS_QUICK if quick else SWEEPS_FULL
    steps = steps or (8 if quick else 15)
    series: dict[str, dict] = {}

    def add(key: str, x: float, res: dict) -> None:
        s = series.setdefault(key, {"x": [], "step_ms": [], "solve_ms": [], "runs": []})
        s["x"].append(x)
        s["step_ms"].append(res.get("step_ms") if res.get("ok") else None)
        s["solve_ms"].append(res.get("solve_ms") if res.get("ok") else None)
        s["runs"].append(res)
        log(f"  growth {key:28s} x={x:<4g} " + (
            f"step {res['step_ms']:8.3f} ms  solve {res['solve_ms']:8.3f} ms"
            if res.get("ok") else f"failed: {res.get('status')} {res.get('message', '')}"))

    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
        warnings.simplefilter("ignore")
        for n in sweeps["n"]:
            text = scenario_text(n, 2, 0, steps=steps, seed=n)
            add("n: hftpc", n, measure(text, "hftpc"))
            add("n: qp-mpc (N=20)", n, measure(text, "qp-mpc"))
        for L in sweeps["L"]:
            text = scenario_text(3, L, 0, steps=steps, seed=100 + L)
            add("L: hftpc", L, measure(text, "hftpc"))
            add("L: qp-mpc (nominal model)", L, measure(text, "qp-mpc"))
        for d in sweeps["d_max"]:
            for method in ("augmented", "lk"):
                if method == "augmented" and d > AUGMENTED_D_MAX:
                    continue  # nz = n (d_max + 1): seconds per step beyond this
                text = scenario_text(2, 2, d, steps=steps, method=method, seed=200 + d)
                add(f"d_max: hftpc {method}", d, measure(text, "hftpc"))
            add("d_max: qp-mpc (N=20)", d, measure(scenario_text(2, 2, d, steps=steps,
                                                                  seed=200 + d), "qp-mpc"))
        for N in sweeps["N"]:
            text = scenario_text(4, 1, 0, steps=steps, horizon=N, seed=300)
            add("N: qp-mpc", N, measure(text, "qp-mpc"))
    for s in series.values():
        s["exponent_step"] = fit_exponent(s["x"], s["step_ms"])
        s["exponent_solve"] = fit_exponent(s["x"], s["solve_ms"])
    return {"sweeps": sweeps, "steps": steps, "series": series}


def plot_growth(growth: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    from hftpc_bench.reporting.canvas import log_ticks

    files = []
    for var, label in (("n", "state dimension n"), ("L", "number of vertices L"),
                       ("d_max", "delay bound d_max"), ("N", "QP horizon N")):
        keys = [k for k in growth["series"] if k.startswith(var + ":")]
        if not keys:
            continue
        fig, ax = plt.subplots(figsize=(8.0, 3.8))
        for k in keys:
            s = growth["series"][k]
            pts = [(x, t) for x, t in zip(s["x"], s["step_ms"], strict=True) if t]
            if not pts:
                continue
            e = s["exponent_step"]
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-",
                      label=f"{k.split(': ', 1)[1]} (slope {e:.2f})" if e is not None else k)
        ax.set_xlabel(label)
        ax.set_ylabel("controller step time, median (ms)")
        log_ticks(ax, "y")
        xs = sorted({float(x) for k in keys for x in growth["series"][k]["x"]})
        ax.set_xticks(xs, [f"{x:g}" for x in xs])  # the measured values, as plain numbers
        ax.xaxis.set_minor_locator(NullLocator())
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        name = f"growth_{var}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        files.append(name)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/bench")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    g = run_growth(args.quick)
    (out / "growth.json").write_text(json.dumps(g, indent=1, default=str))
    plot_growth(g, out)
    for k, s in g["series"].items():
        print(f"{k:30s} exponent (step) {s['exponent_step']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
