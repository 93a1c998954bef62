"""The `hftpc-bench` command: a thin layer that parses, calls one library function and maps
errors to exit codes (0 ok, 1 regression, 2 invalid input, 3 the run failed)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from hftpc_bench.cli_help import add_epilogs, readable_value_names
from hftpc_bench.errors import HftpcError, InputError
from hftpc_bench.reporting.console import StepProgress, json_document, print_summary_table

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Benchmark fault-tolerant predictive controllers (HFTPC vs QP-MPC).")


def _fail(exc: HftpcError) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(exc.exit_code)


PLUGIN_HELP = ("a .py file registering extra controllers or plants (repeatable; "
               "docs/extending.md); workers and fresh processes load it too")


COMPARE_HELP = ("SUBJECT,REFERENCE: the two controllers the ratios and Findings compare "
                "(default: the scenario's controllers.compare, else hftpc,qp-mpc when both "
                "run)")


def _plugin_option():
    return typer.Option(None, "--plugin", help=PLUGIN_HELP)


def _use_plugins(files: list[Path] | None) -> None:
    """Name the plugin files in HFTPC_BENCH_PLUGINS and load them now (exit 2 for a file
    that is missing, fails to import or registers nothing)."""
    from hftpc_bench.controllers.registry import controller_names
    from hftpc_bench.plugins import add_plugin_files

    try:
        if files:
            add_plugin_files([str(f) for f in files])
        controller_names()  # discovery: the plugins' errors surface here, before any work
    except HftpcError as exc:
        _fail(exc)


readable_value_names()  # click-style value names in --help (cli_help.py)


def _version(value: bool) -> None:
    if value:
        from hftpc_bench import __version__

        typer.echo(f"hftpc-bench {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="print the version and exit")) -> None:
    """Benchmark fault-tolerant predictive controllers (HFTPC vs QP-MPC)."""


@app.command()
def run(
    scenario: Path = typer.Argument(..., help="Scenario YAML file, or a shipped scenario's "
                                              "name (hftpc-bench list)"),
    controller: list[str] | None = typer.Option(None, "--controller", "-c",
                                                   help="a registered controller (hftpc-bench "
                                                        "list) or a variant label the "
                                                        "scenario defines (repeatable; "
                                                        "default: the scenario's)"),
    compare: str | None = typer.Option(None, "--compare", help=COMPARE_HELP),
    qp_solver: str | None = typer.Option(None, help="QP backend for qp-mpc (default daqp)"),
    sdp_solver: str | None = typer.Option(None, help="SDP solver for hftpc (default clarabel)"),
    horizon: int | None = typer.Option(None, help="horizon N of every controller that has "
                                                  "one (qp-mpc, robust-qp-mpc)"),
    steps: int | None = typer.Option(None, help="number of steps (default: the scenario's)"),
    seed: int | None = typer.Option(None, help="random seed (default: the scenario's)"),
    out: str | None = typer.Option(None, help="run directory (default results/<name>-<time>)"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing run directory"),
    no_plots: bool = typer.Option(False, "--no-plots", help="skip the figures"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress, no table: only the "
                                                            "run directory"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON document (the table "
                                                       "rows, the summary) on stdout; "
                                                       "everything else goes to stderr"),
    max_wall: float | None = typer.Option(None, help="wall-clock limit per controller (s)"),
    plugin: list[Path] | None = _plugin_option(),
) -> None:
    """Run the controllers side by side on one scenario and write a run directory.

    Prints the comparison table and the run directory; table.md and report.html there hold
    the full definitions."""
    import json
    from contextlib import nullcontext

    from hftpc_bench.reporting.streams import stdout_to_stderr
    from hftpc_bench.spec.scenario import load_scenario, override_settings
    from hftpc_bench.studies.run import run_scenario

    try:
        with stdout_to_stderr() if as_json else nullcontext():  # stdout: the JSON only
            _use_plugins(plugin)
            sc = load_scenario(scenario)
            sc = override_settings(sc, qp_solver=qp_solver, sdp_solver=sdp_solver,
                                   horizon=horizon, controllers=controller, steps=steps,
                                   compare=compare)
            outcome = run_scenario(sc, list(controller) if controller else None, out=out,
                                   steps=steps, seed=seed, plots=not no_plots, force=force,
                                   progress_factory=StepProgress(not quiet),
                                   max_wall_s=max_wall, argv=sys.argv)
    except HftpcError as exc:
        _fail(exc)
        return
    if as_json:
        typer.echo(json.dumps(json_document(outcome), indent=2, allow_nan=False))
    else:
        if not quiet:
            print_summary_table(outcome)
            typer.echo(f"definitions and figures: {outcome.run_dir / 'table.md'}, "
                       f"{outcome.run_dir / 'report.html'}")
        typer.echo(f"run directory: {outcome.run_dir}")
    if outcome.status == "interrupted":
        typer.echo(f"error: interrupted ({outcome.stop_reason or 'stopped'}): "
                   f"{outcome.run_dir} holds every completed step (manifest status "
                   "'interrupted')", err=True)
        raise typer.Exit(3)
    if outcome.status == "incomplete":
        typer.echo("error: the steps are in steps.parquet, but a part of the results failed "
                   "(manifest.json, status 'incomplete'): " + "; ".join(outcome.errors),
                   err=True)
        raise typer.Exit(3)


@app.command()
def validate(
    files: list[Path] = typer.Argument(..., help="Scenario YAML files"),
    design: bool = typer.Option(True, help="also check design-time LMI feasibility"),
    plugin: list[Path] | None = _plugin_option(),
) -> None:
    """Check scenario files: schema, dimensions, weights, controllability, detectability."""
    _use_plugins(plugin)
    from hftpc_bench.model.diagnostics import diagnose
    from hftpc_bench.spec.scenario import load_scenario

    worst = 0
    for f in files:
        try:
            sc = load_scenario(f)
        except InputError as exc:
            typer.echo(f"INVALID {exc}")
            worst = 2
            continue
        try:  # numerical trouble in a check is reported, never a traceback
            d = diagnose(sc)
            radius = d.radius_text()
            notes = list(d.warnings)
        except Exception as exc:  # noqa: BLE001
            radius, notes = "spectral radius unknown", [
                f"the structural checks could not be computed ({type(exc).__name__}: {exc})"]
        if design:
            from hftpc_bench.controllers.design import design_notes

            try:
                notes.extend(design_notes(sc))
            except HftpcError as exc:
                notes.append(f"design check: {exc}")
            except Exception as exc:  # noqa: BLE001
                notes.append(f"the design check could not be completed "
                             f"({type(exc).__name__}: {exc})")
        m = sc.model
        head = (f"OK {f}: '{sc.name}', n={m.n} m={m.m} p={m.p}, {len(m.modes)} mode(s), "
                f"{sc.steps} steps of {sc.Ts:g} s, {radius}")
        typer.echo(head + ("; " + "; ".join(notes) if notes else ""))
    if worst:
        raise typer.Exit(worst)


@app.command(name="list")
def list_cmd(plugin: list[Path] | None = _plugin_option()) -> None:
    """Shipped scenarios, controllers and the solvers installed here."""
    _use_plugins(plugin)
    from hftpc_bench.backends.qp import installed_qp_solvers
    from hftpc_bench.backends.sdp import installed_sdp_solvers
    from hftpc_bench.controllers import controller_names
    from hftpc_bench.spec.scenario import shipped_scenarios

    typer.echo("scenarios (run by name or path):")
    paths = shipped_scenarios()
    width = max((len(p.with_suffix("").name) for p in paths), default=0)
    for path in paths:
        typer.echo(f"  {path.with_suffix('').name:{width}s}  {path}")
    from hftpc_bench.spec.scenario import shipped_names
    from hftpc_bench.spec.testsets import set_names

    sweeps = list(shipped_names("sweeps"))
    typer.echo("sweeps (hftpc-bench sweep NAME): " + (", ".join(sweeps) or "none"))
    typer.echo("test sets (hftpc-bench suite NAME): " + (", ".join(set_names()) or "none"))
    typer.echo("controllers: " + ", ".join(controller_names()))
    typer.echo("QP solvers (qp-mpc --qp-solver): " + ", ".join(installed_qp_solvers()))
    typer.echo("SDP solvers (hftpc --sdp-solver): " + ", ".join(installed_sdp_solvers()))


@app.command()
def report(run_dir: Path = typer.Argument(..., help="A run directory (or a sweep directory)"),
           no_plots: bool = typer.Option(False, "--no-plots",
                                         help="rebuild table.md and report.html only, keep "
                                              "the figures as they are")) -> None:
    """Rebuild table.md, figures/ and report.html from a run directory's stored data
    (or a sweep directory's aggregate report from its finished tasks)."""
    from hftpc_bench.reporting.rebuild import rebuild

    try:
        if (run_dir / "plan.json").is_file():  # a sweep directory
            from hftpc_bench.studies.sweep.driver import build_report

            agg = build_report(run_dir, figures=not no_plots)
            typer.echo(f"rebuilt the sweep report in {run_dir} ({len(agg)} sections)")
            return
        from hftpc_bench.studies.recover import needs_recovery, recover_run

        if needs_recovery(run_dir):  # a killed run, or one whose results failed to write
            out = recover_run(run_dir, plots=not no_plots)
            kept = ", ".join(f"{n}: {k} steps" for n, k in out["recovered"].items())
            typer.echo(f"{run_dir}: the run did not finish; rebuilt from steps.partial/ "
                       f"({kept}), manifest status 'incomplete'", err=True)
        else:
            typer.echo(f"rebuilding table.md{'' if no_plots else ', figures/'} and report.html "
                       f"in {run_dir} ...", err=True)
            out = rebuild(run_dir, plots=not no_plots)
    except HftpcError as exc:
        _fail(exc)
        return
    typer.echo(f"wrote {out['table']}, {len(out['figures'])} figure(s), {out['report']}")


@app.command()
def compare(run_a: Path = typer.Argument(..., help="the first run directory (A)"),
            run_b: Path = typer.Argument(..., help="the second run directory (B)")) -> None:
    """Two runs side by side with ratios B/A."""
    from hftpc_bench.reporting.compare import compare_runs

    try:
        typer.echo(compare_runs(run_a, run_b))
    except HftpcError as exc:
        _fail(exc)


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="Sweep YAML file"),
    workers: int | None = typer.Option(None, help="worker processes (default: CPU count)"),
    scheduler: str | None = typer.Option(None, help="dask scheduler ADDRESS (its workers), "
                                                    "or 'local' for a LocalCluster of "
                                                    "--workers"),
    out: str | None = typer.Option(None, help="output directory (default "
                                              "results/sweep-<name>)"),
    resume: bool = typer.Option(False, "--resume", help="skip tasks whose part file already "
                                                        "exists"),
    force: bool = typer.Option(False, "--force", help="remove a previous sweep's results in "
                                                      "the output directory and start anew"),
    steps: int | None = typer.Option(None, help="steps per task (overrides the sweep's)"),
    compare: str | None = typer.Option(None, "--compare", help=COMPARE_HELP.replace(
        "scenario's controllers.compare", "sweep's compare:, else its base scenario's")),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar, no summary"),
    plugin: list[Path] | None = _plugin_option(),
) -> None:
    """Grid / Monte Carlo robustness study: every axis point x controller, in parallel."""
    _use_plugins(plugin)
    from hftpc_bench.studies.sweep.driver import run_sweep
    from hftpc_bench.studies.sweep.spec import load_sweep

    try:
        sw = load_sweep(sweep_file, steps=steps, compare=compare)
        outcome = run_sweep(sw, workers=workers, scheduler=scheduler, out=out, resume=resume,
                            force=force,
                            progress_factory=StepProgress(not quiet, unit="tasks"),
                            argv=sys.argv)
    except HftpcError as exc:
        _fail(exc)
        return
    if not quiet:
        for name, e in outcome.aggregate.get("controllers", {}).items():
            rate = e.get("success_rate")
            typer.echo(f"{name}: {e.get('done', 0)}/{e.get('tasks', 0)} done, success "
                       f"{'—' if rate is None else f'{100 * rate:.0f} %'}, median step "
                       f"{e.get('step_ms_median_sgm') or float('nan'):.3g} ms (shifted geo. mean)")
        typer.echo(f"{outcome.ran} task(s) run, {outcome.skipped} already done, "
                   f"{outcome.errors} error(s); {outcome.executor}; {outcome.exec_s:.1f} s")
    typer.echo(f"sweep directory: {outcome.out_dir}")
    if outcome.status == "interrupted":
        typer.echo(f"error: interrupted ({outcome.stop_reason}): {outcome.done} of "
                   f"{outcome.tasks_total} tasks done, kept in {outcome.out_dir / 'parts'}; "
                   f"rerun with --resume to finish", err=True)
        raise typer.Exit(3)


@app.command()
def suite(
    testset: str = typer.Argument(..., help="test set name (scenarios/sets/<name>) or set.yaml"),
    controllers: list[str] | None = typer.Option(
        None, "--controllers", "-c", help="controllers (repeatable or comma-separated; "
                                          "default: the set's)"),
    workers: int | None = typer.Option(None, help="worker processes (default: CPU count)"),
    scheduler: str | None = typer.Option(None, help="dask scheduler ADDRESS, or 'local'"),
    out: str | None = typer.Option(None, help="output directory (default results/suite-<set>)"),
    max_wall: float | None = typer.Option(None, help="wall-clock limit per task (s)"),
    no_plots: bool = typer.Option(False, "--no-plots", help="skip the performance profiles"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar, no table"),
    plugin: list[Path] | None = _plugin_option(),
) -> None:
    """Every controller on every problem of a test set; qpbenchmark-style report."""
    _use_plugins(plugin)
    from hftpc_bench.spec.testsets import load_testset
    from hftpc_bench.studies.suite import run_suite

    names = [c.strip() for item in controllers or [] for c in item.split(",") if c.strip()]
    try:
        ts = load_testset(testset)
        outcome = run_suite(ts, controllers=names or None, workers=workers, scheduler=scheduler,
                            out=out, max_wall_s=max_wall, figures=not no_plots,
                            progress=StepProgress(not quiet, unit="tasks"), argv=sys.argv)
    except HftpcError as exc:
        _fail(exc)
        return
    if not quiet:
        typer.echo((outcome.out_dir / "report.md").read_text(encoding="utf-8"))
    typer.echo(f"suite directory: {outcome.out_dir} ({outcome.wall_s:.1f} s, {outcome.executor})")
    rep = outcome.report
    if rep["run"]["status"] == "interrupted":
        typer.echo(f"error: interrupted: {rep['run']['tasks_done']} of {rep['run']['tasks']} "
                   f"tasks done, reported in {outcome.out_dir}", err=True)
        raise typer.Exit(3)


@app.command()
def regress(
    baseline: Path = typer.Option(Path("results/baseline.json"), help="baseline JSON file"),
    scenarios: list[str] | None = typer.Option(
        None, "--scenarios", "-s", help="subset of the regression set (repeatable or "
                                        "comma-separated; default: all six)"),
    update: bool = typer.Option(False, "--update", help="record a new baseline instead"),
    fail_on_timing: bool = typer.Option(False, "--fail-on-timing",
                                        help="let the timing verdict fail the exit code"),
    timing_threshold: float | None = typer.Option(
        None, help="the smallest relative slowdown flagged (default: 0.15 against the "
                   "reference timed in this job; 0.25, the floor of each pair's threshold, "
                   "against the baseline's timings)"),
    alpha: float = typer.Option(0.01, help="significance level of the Mann-Whitney U test"),
    steps: int | None = typer.Option(None, help="steps per scenario (default: the "
                                                   "baseline's; with --update: the set's)"),
    repeats: int | None = typer.Option(None, help="closed-loop repeats for timing samples "
                                                     "(default 3)"),
    min_cpu_share: float = typer.Option(0.8, help="judge a pair's timing only when this "
                                                  "share of its steps ran unpreempted (had "
                                                  "the CPU >= 90% of the step) in a repeat"),
    max_passes: int = typer.Option(3, help="timing passes at most: a flagged or busy pair "
                                           "is re-measured in a fresh process and fails "
                                           "only if the next judged pass confirms it"),
    noise_passes: int = typer.Option(5, help="with --update: unchanged passes whose spread "
                                             "sets each pair's timing threshold"),
    timing_only: bool = typer.Option(False, "--timing-only",
                                     help="with --update: record new timings only, keeping "
                                          "(and checking) the deterministic part; needs "
                                          "--reason"),
    reason: str | None = typer.Option(None, help="with --update: why (e.g. the intended "
                                                 "slowdown being accepted), stored in the "
                                                 "baseline's manifest"),
    reference: Path | None = typer.Option(
        None, "--reference", help="a checkout of the reference code to time against (default: "
                                  "the baseline's reference commit, checked out in a "
                                  "temporary git worktree)"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="print the verdict line only"),
    verbose: bool = typer.Option(False, "--verbose", "-v",
                                 help="the gates' full definitions (progress lines go to stderr "
                                      "unless --quiet)"),
    plugin: list[Path] | None = _plugin_option(),
) -> None:
    """CI regression gate: deterministic signals vs the baseline, and timing A/B against the
    reference commit in this job."""
    _use_plugins(plugin)
    from hftpc_bench.errors import RegressionFound
    from hftpc_bench.studies.regress.command import run_regress

    progress = None if quiet else (lambda line: typer.echo(line, err=True))  # on stderr
    try:
        rep = run_regress(baseline, scenarios=scenarios, update=update,
                          fail_on_timing=fail_on_timing, timing_threshold=timing_threshold,
                          alpha=alpha, steps=steps, repeats=repeats,
                          min_cpu_share=min_cpu_share, max_passes=max_passes,
                          noise_passes=noise_passes, timing_only=timing_only, reason=reason,
                          reference=reference, progress=progress)
    except HftpcError as exc:
        _fail(exc)
        return
    typer.echo(rep.verdict_line() if quiet else rep.render(verbose=verbose))
    if rep.regressed:
        _fail(RegressionFound(rep.verdict_line()))


class _Interrupted(BaseException):  # noqa: N818 - a stop, not an error
    """SIGINT/SIGTERM outside a run's loop (a BaseException: nothing on the way swallows it)."""


def main() -> None:
    """The entry point: no traceback ever reaches the user. An error the library did not
    foresee is still one line on stderr and exit 3 (the run directory, if any, is marked by
    the run itself); a MemoryError says what ran out."""
    import signal

    def terminated(signum, _frame):  # outside a run loop (whose handlers record the stop)
        raise _Interrupted(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGINT):  # not KeyboardInterrupt: typer exits 130
        try:
            signal.signal(sig, terminated)
        except (ValueError, OSError):  # pragma: no cover - not the main thread
            pass
    try:
        app()  # usage errors and exit codes are handled inside (SystemExit passes here)
    except (KeyboardInterrupt, _Interrupted) as exc:  # outside a run's loop
        typer.echo(f"error: interrupted ({exc.args[0] if exc.args else 'SIGINT'}) outside a "
                   "run's loop; a run directory it had begun says so in its manifest.json",
                   err=True)
        sys.exit(3)
    except HftpcError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except MemoryError:
        typer.echo("error: out of memory (lower the steps or the model size; see "
                   "docs/bad-inputs.md, resource limits)", err=True)
        sys.exit(3)
    except OSError as exc:  # a full disk, a read-only file system, ...
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        typer.echo(f"error: {exc.strerror or exc}{where}", err=True)
        sys.exit(3)
    except Exception as exc:  # noqa: BLE001 - the last net: one line, never a traceback
        typer.echo(f"error: internal error, please report it: {type(exc).__name__}: {exc}",
                   err=True)
        sys.exit(3)


add_epilogs(app)  # examples and exit codes under each command's --help (cli_help.py)


if __name__ == "__main__":
    main()
