"""What a run prints on the terminal: progress on stderr while the closed loops run, the
comparison table (table.md's rows) and the `run --json` document. The CLI calls these; the
library never prints."""

from __future__ import annotations

import sys


class StepProgress:
    """Progress on stderr: a rich bar on a terminal, a plain line every `every` seconds when
    piped (CI, a log), nothing when quiet."""

    def __init__(self, enabled: bool, *, every: float = 5.0, unit: str = "steps") -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.every = every
        self.unit = unit  # what is counted: a run's steps, a sweep's tasks

    def note(self, text: str) -> None:
        """A one-line announcement of a silent phase (writing the figures and the report)."""
        if self.enabled:
            print(text, file=sys.stderr, flush=True)

    def __call__(self, name: str, total: int):
        if not self.enabled:
            return None
        if not self.tty:
            return LineProgress(name, total, self.every, self.unit)
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        prog = Progress(TextColumn(f"[bold]{name}[/bold]"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TimeRemainingColumn(), transient=False)
        prog.start()
        task = prog.add_task(name, total=total)

        class Bar:
            def advance(self, n: int = 1) -> None:
                prog.advance(task, n)

            def close(self) -> None:
                prog.stop()

        return Bar()


class LineProgress:
    """One stderr line per `every` seconds ("hftpc: 120/250 steps, 12 s"), and one at the end.

    A daemon thread keeps the lines coming while nothing advances (a sweep's first tasks,
    a long step), so a piped log never goes silent for longer than `every`."""

    def __init__(self, name: str, total: int, every: float, unit: str = "steps", *,
                 ticker: bool = True) -> None:
        import threading
        import time

        self._clock = time.monotonic
        self.name, self.total, self.every, self.unit = name, total, every, unit
        self.done = 0
        self.t0 = self._clock()
        self.next = self.t0 + every
        self._lock = threading.Lock()
        self._stop = threading.Event()
        if ticker and every > 0:
            threading.Thread(target=self._tick, name="progress-lines", daemon=True).start()

    def _tick(self) -> None:
        while not self._stop.wait(min(self.every, 1.0)):
            self._maybe_line()

    def _line(self) -> None:
        print(f"{self.name}: {self.done}/{self.total} {self.unit}, "
              f"{self._clock() - self.t0:.0f} s", file=sys.stderr, flush=True)

    def _maybe_line(self) -> None:
        with self._lock:
            if self._clock() >= self.next and not self._stop.is_set():
                self.next = self._clock() + self.every
                self._line()

    def advance(self, n: int = 1) -> None:
        self.done += n
        self._maybe_line()

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            self._line()


def print_summary_table(outcome) -> None:
    """The comparison rows (table.md's table without its definitions) as a rich table."""
    from rich.console import Console
    from rich.table import Table

    from hftpc_bench.reporting.table import row_label, table_rows

    summary = outcome.summary
    meta = summary.get("meta") or {}
    names = list(summary.get("controllers") or {})
    tab = Table(title=f"{summary.get('scenario')}: {outcome.status}", title_justify="left")
    tab.add_column("")
    for n in names:
        tab.add_column(n, justify="right")
    for canonical, cells in table_rows(summary, meta):
        if all(str(c).strip() in ("", "—") for c in cells):
            continue  # a row with no figure for any controller says nothing here (table.md has it)
        tab.add_row(row_label(canonical, meta), *cells)
    ns = [f"{n} n = {((c.get('timing') or {}).get('step_ms') or {}).get('n', '—')}"
          for n, c in (summary.get("controllers") or {}).items()]
    tab.caption = ("times: over the solver steps, the timed steps (after the warm-up row) that "
                   "called a solver (" + ", ".join(ns) + "); "
                   "definitions in table.md")
    tab.caption_justify = "left"
    Console(width=max(100, Console().width)).print(tab)


def json_document(outcome) -> dict:
    """What `run --json` prints: the table rows as printed, and the full summary."""
    from hftpc_bench.reporting.row_values import numbered_rows
    from hftpc_bench.reporting.table import row_label

    summary = outcome.summary
    meta = summary.get("meta") or {}
    names = list(summary.get("controllers") or {})
    # "values": the cells as printed; "numbers": the same cells as numbers (a float,
    # [lo, hi] for an interval, a list per fault onset; null where a cell has none)
    rows = [{"name": row_label(c, meta), "row": c, "values": {n: str(v) for n, v in
                                                               cells.items()},
             "numbers": {n: v.value for n, v in cells.items()}}
            for c, cells in numbered_rows(summary, meta)]
    return {"run_dir": str(outcome.run_dir), "status": outcome.status,
            "scenario": summary.get("scenario"), "controllers": names, "table": rows,
            "summary": summary}
