"""`regress`: the CI regression gate.

A fixed, short benchmark set (the four seed scenarios and the two validation scenarios, both
controllers, a bounded number of steps, a fixed seed) is run and compared with a committed
baseline (results/baseline.json).

* Hard gates on deterministic signals, per (scenario, controller): run status and steps run,
  status counts, certified / uncertified / failed step counts, iteration counts (exactly,
  only for solvers whose counts are deterministic and only when the environment matches the
  baseline's; otherwise a warning), the x and u trajectories and the headline metrics within
  stated tolerances, and agreement between repeats of the same run (determinism).
* A timing gate on ratios measured in the same process, never on absolute seconds from
  another machine: two signals per pair, the whole controller step and the solver call
  inside it (`timing_samples`), each step's fastest of R repeats (noise only adds time)
  divided by the median of a fixed calibration kernel timed in blocks interleaved with the
  controller runs. The statistics live in timing_gate.py: a signal is flagged when the
  median over steps of current/baseline exceeds the pair's own threshold (from the spread of
  the unchanged passes `--update` records) AND a Mann-Whitney U test says the samples differ
  (asv-style); a flagged or starved ("busy") pair is re-measured in a fresh process, and a
  flag counts only when the next judged pass confirms it. Confirmed slowdowns fail the gate
  when asked (`fail_on_timing`, as CI does). BLAS and OpenMP run single-threaded.
* The baseline records a digest of its deterministic part and an update history (kind,
  reason); a timing-only update (accepting an intended slowdown) must keep the digest, and
  the gate checks both. See docs/regress.md.

The pipeline, one module per stage (imports point up this list, never down):

* benchmark_set.py: the regression set (scenarios, step counts, controllers, seed);
* deterministic.py: the deterministic gates of one pair, and their tolerances;
* measure.py: one pass (the closed loops, their samples, the calibration kernel, the
  fresh-process pass);
* timing.py: the timing gate of each pass around timing_gate.py's statistics;
* baseline.py: the baseline file (document, reading, digest, history, environment diff);
* render.py: the report, its tables and the verdict line;
* command.py: `run_regress`, which runs the stages in order.

Only the CLI imports the package (command.run_regress); none of it imports the CLI.
"""
