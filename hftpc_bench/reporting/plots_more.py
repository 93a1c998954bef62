"""The figures beyond the tracked output: every state, the fault detection (‖f̂‖ against the
detector's threshold, its flag, the observer residual), the per-step certificate and
feasibility (γ(k), status), and the mode as the T–S rule weights of a fuzzy scenario.

The same conventions as plots.py (canvas.py: fixed colours and line styles per controller,
legends outside the data, Agg canvas per figure).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hftpc_bench.reporting.canvas import (
    ROW_HEIGHT,
    add_title,
    as_array,
    controller_order,
    controller_rows,
    draw_onsets,
    indexed_columns,
    legend_outside,
    line_color,
    line_style,
    log_ticks,
    mark_no_data,
    new_figure,
    save_png,
    signal_label,
    time_axis,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd


def readable(name: str) -> str:
    """A mode identifier as a label: "rule1_theta_near_0" -> "rule1 theta near 0"."""
    return str(name).replace("_", " ")


def plot_states(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Every state (true, solid) per controller, the observer's estimate dashed and pale."""
    Ts = float(meta.get("Ts", 1.0))
    x_cols = indexed_columns(list(df.columns), "x_")
    names = controller_order(df, meta)
    rows = max(1, len(x_cols))
    fig, axes = new_figure(rows, 1, row_height=ROW_HEIGHT * 0.75)
    for r, col in enumerate(x_cols):
        ax = axes[r, 0]
        hat = col.replace("x_", "xhat_", 1)
        for j, name in enumerate(names):
            d = controller_rows(df, name)
            t = time_axis(d, Ts)
            ax.plot(t, as_array(d[col]), color=line_color(j), ls=line_style(j), lw=1.1,
                    label=name)
            if hat in d.columns:
                ax.plot(t, as_array(d[hat]), color=line_color(j), lw=0.8, ls="--",
                        alpha=0.45, label=f"{name} estimate x̂")
        draw_onsets(ax, meta, label=r == 0)
        ax.set_ylabel(signal_label(meta, "states", int(col[2:]), "x"), fontsize=8)
        ax.grid(True, lw=0.3)
        if r == 0:
            legend_outside(ax)
    if not x_cols:
        mark_no_data(axes[0, 0], "no state columns")
    axes[-1, 0].set_xlabel("time (s)")
    add_title(fig, meta, "states (true) and the observer's estimate")
    return save_png(fig, path)


def plot_detection(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """‖f̂‖ per controller against the detector threshold (the detector fires after `hold`
    steps above it, then latches; estimation/observer.py), the instant it fired, and the
    observer's output residual ‖y − C ẑ(k|k−1)‖ (log scale)."""
    Ts = float(meta.get("Ts", 1.0))
    det = (meta.get("figures") or {}).get("detector") or {}
    thr = det.get("threshold")
    names = controller_order(df, meta)
    fig, axes = new_figure(2, 1, row_height=ROW_HEIGHT * 0.9)
    nax, rax = axes[0, 0], axes[1, 0]
    hat_cols = [c for c in indexed_columns(list(df.columns), "fa_hat_")
                + indexed_columns(list(df.columns), "fs_hat_")]
    resid_drawn = False
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        t = time_axis(d, Ts)
        if hat_cols:
            f = np.column_stack([np.nan_to_num(as_array(d[c])) for c in hat_cols])
            nax.plot(t, np.linalg.norm(f, axis=1), color=line_color(j), ls=line_style(j),
                     lw=0.9, label=f"{name} ‖f̂‖")
        if "fault_detected" in d.columns:
            flag = d["fault_detected"].to_numpy(dtype=bool, na_value=False)
            if flag.any():
                t_det = float(t[np.argmax(flag)])
                nax.axvline(t_det, color=line_color(j), lw=1.3, ls=":",
                            label=f"{name} detector raised ({t_det:g} s)")
        if "residual" in d.columns:
            res = as_array(d["residual"]).copy()
            res[~(res > 0)] = np.nan
            if np.isfinite(res).any():
                resid_drawn = True
                rax.plot(t, res, color=line_color(j), ls=line_style(j), lw=0.8, label=name)
    if thr is not None and math.isfinite(float(thr)):
        hold = det.get("hold")
        nax.axhline(float(thr), color="k", lw=0.9, ls="-.",
                    label=f"threshold {float(thr):g}" + (f" (for {hold} steps)" if hold else ""))
    draw_onsets(nax, meta)
    draw_onsets(rax, meta, label=False)
    if not hat_cols:
        mark_no_data(nax, "no fault estimate (observer estimates none)")
    if resid_drawn:
        rax.set_yscale("log")
        log_ticks(rax, "y")
    else:
        mark_no_data(rax, "no residual recorded")
    nax.set_ylabel("‖f̂‖ (fault units)", fontsize=8)
    rax.set_ylabel("residual ‖y − Cẑ‖, log", fontsize=8)
    rax.set_xlabel("time (s)")
    for ax in (nax, rax):
        ax.grid(True, lw=0.3)
        legend_outside(ax)
    add_title(fig, meta, "fault detection: ‖f̂‖ against the threshold, observer residual")
    return save_png(fig, path)


#: the step status groups as the certificate figure's rows (evaluation/statuses.py)
_GROUP_ROWS = ("solution", "skipped", "inaccurate", "infeasible", "failed")


def plot_certificate(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """γ(k), the certified cost bound of each step (controllers that have one: hftpc), and
    per controller which status group every step fell in (solved, skipped at the target,
    inaccurate, infeasible, failed) — feasibility over time."""
    from hftpc_bench.evaluation.statuses import status_group

    Ts = float(meta.get("Ts", 1.0))
    names = controller_order(df, meta)
    fig, axes = new_figure(2, 1, row_height=ROW_HEIGHT * 0.9)
    gax, sax = axes[0, 0], axes[1, 0]
    g_drawn = False
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        t = time_axis(d, Ts)
        if "gamma" in d.columns:
            g = as_array(d["gamma"]).copy()
            g[~(g > 0)] = np.nan
            if np.isfinite(g).any():
                g_drawn = True
                gax.plot(t, g, color=line_color(j), ls=line_style(j), lw=1.0, label=f"{name} γ(k)")
                if "certified" in d.columns:
                    bad = as_array(d["certified"]) == 0
                    if bad.any():
                        gax.plot(t[bad], g[bad], "x", color=line_color(j), ms=5,
                                 label=f"{name} uncertified step")
        if "status" in d.columns:
            groups = [status_group(s) if s else "failed"
                      for s in d["status"].tolist()]
            y = np.array([_GROUP_ROWS.index(gr) if gr in _GROUP_ROWS else len(_GROUP_ROWS) - 1
                          for gr in groups], dtype=float)
            off = (j - (len(names) - 1) / 2) * 0.18
            sax.plot(t, y + off, "|", color=line_color(j), ms=6, label=name)
    if g_drawn:
        gax.set_yscale("log")
        log_ticks(gax, "y")
    else:
        mark_no_data(gax, "no controller records γ (none of these has a certificate)")
    sax.set_yticks(range(len(_GROUP_ROWS)), _GROUP_ROWS, fontsize=7)
    sax.set_ylim(-0.6, len(_GROUP_ROWS) - 0.4)
    draw_onsets(gax, meta)
    draw_onsets(sax, meta, label=False)
    gax.set_ylabel("γ(k), log", fontsize=8)
    sax.set_ylabel("step status", fontsize=8)
    sax.set_xlabel("time (s)")
    for ax in (gax, sax):
        ax.grid(True, lw=0.3)
        legend_outside(ax)
    add_title(fig, meta, "certificate γ(k) and feasibility per step")
    return save_png(fig, path)


def fuzzy_weights(df_rows: pd.DataFrame, fuzzy: dict) -> np.ndarray | None:
    """The T–S rule weights h_i(z(k)) of one controller's rows, from the premise state."""
    from hftpc_bench.model.records import Membership
    from hftpc_bench.model.switching import membership_values

    col = f"x_{int(fuzzy.get('premise_index', 0))}"
    if col not in df_rows.columns:
        return None
    mems = tuple(Membership(**m) for m in fuzzy.get("memberships") or [])
    if not mems:
        return None
    return np.array([membership_values(mems, z) for z in as_array(df_rows[col])])


def plot_fuzzy_mode(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """The T–S model's rule weights h_i(θ(k)) over time per controller: a fuzzy model blends
    its rules, it does not switch between them."""
    Ts = float(meta.get("Ts", 1.0))
    fuzzy = (meta.get("figures") or {}).get("fuzzy") or {}
    names = controller_order(df, meta)
    modes = [readable(m) for m in meta.get("mode_names") or []]
    rows = max(1, len(names))
    fig, axes = new_figure(rows, 1, row_height=ROW_HEIGHT * 0.7)
    for j, name in enumerate(names):
        ax = axes[j, 0]
        d = controller_rows(df, name)
        w = fuzzy_weights(d, fuzzy)
        if w is None:
            mark_no_data(ax, "no premise state recorded")
            continue
        t = time_axis(d, Ts)
        for i in range(w.shape[1]):
            ax.plot(t, w[:, i], color=f"C{i}", ls=line_style(i), lw=1.2,
                    label=f"h{i + 1}: {modes[i] if i < len(modes) else i}")
        ax.set_ylim(-0.05, 1.05)
        draw_onsets(ax, meta, label=j == 0)
        ax.set_ylabel(f"rule weight\n{name}", fontsize=8)
        ax.grid(True, lw=0.3)
        legend_outside(ax)
    axes[-1, 0].set_xlabel("time (s)")
    add_title(fig, meta, "T–S rule weights h_i(premise) over time")
    return save_png(fig, path)
