"""`sweep`: grid and Monte Carlo robustness studies over one base scenario.

A sweep file names a base scenario, the controllers, a master seed, optional fixed overrides
(``set: {key.path: value}``) and *axes*; each axis is a key path into the base scenario's YAML
document (``faults[2].magnitude``, ``plant.parameters.mass_scale``, ``seed``) with either grid
``values`` or seeded ``random`` draws (``{low, high, count}``, ``integer: true``, or
``{choices, count}``). A *point* is one combination of axis values: the product of the grid
axes times the Monte Carlo samples (all random axes are drawn jointly, so they share one
``count``). A *task* is one (point, controller) closed loop.

Seeds: each point's seed comes from ``SeedSequence(seed).spawn(n_points)``; when an axis sweeps
the scenario's own ``seed`` key, that value is the point's seed instead. Steps: ``--steps``,
else the sweep's ``steps``, else the scenario's, replace the run length as ``run --steps``
does (fault onsets past a shortened end are simply not reached).

Why it is built this way:

* every point's document is validated up front with the same `scenario_from_doc` as ``run``,
  so a bad value fails in a second with the sweep file, the axis and the line, before any
  worker starts;
* a task carries only the base scenario's *text* and the overrides (plain data); the worker
  rebuilds the scenario and the controller itself, so no solver state is ever pickled and the
  same function runs in a local process pool or on a dask cluster;
* every point gets one seed from ``SeedSequence(master).spawn(n_points)``, shared by all
  controllers, so they see the same plant, delays and noise;
* each finished task is written at once as its own small parquet part (atomic rename), so a
  killed sweep keeps what finished and ``--resume`` skips it; task ids are hashes of what
  determines the result, so a changed sweep never reuses a stale part.

The output directory (default ``results/sweep-<name>/``)::

    manifest.json     environment(), sweep and base hashes, every session's command line,
                      executor, workers, counts and status (complete | interrupted)
    plan.json         every task: id, point, controller, seed, axis values
    parts/<id>.parquet        one row per finished task, written atomically as it finishes
    parts/<id>.error.parquet  a task whose worker raised (run again by --resume)
    tasks.parquet     the parts of this plan, consolidated (rebuilt by every report)
    aggregate.json, aggregate.md, figures/vs_<axis>.png

The pipeline, one module per stage: `spec` (the sweep file: axes, points, seeds, validation),
`worker` (one task in a worker process), `executors` (local processes or dask), `driver`
(submitting, progress, interruption, resume, the report), `store` (the sweep directory on
disk), `aggregate` (statistics across points, aggregate.md) and `figures`.
"""
