"""The regression set: which scenarios, controllers, step counts and seed `regress` runs.

Fixed so that a baseline recorded once stays comparable: a short run of each seed scenario
and each validation scenario, the two controllers of PAIR, one seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hftpc_bench.errors import InputError
from hftpc_bench.evaluation.comparison import DEFAULT, Comparison

#: the set's two controllers, subject then reference: the per-scenario "subject/reference"
#: step ratio compares them (any registered controllers; the baseline records these)
PAIR: Comparison = DEFAULT
CONTROLLERS: tuple[str, ...] = PAIR.names
PAIR_LABEL = f"{PAIR.subject}/{PAIR.reference}"  # the ratio row's subject: hftpc/qp-mpc

#: the benchmark set: name -> (file relative to the checkout, default steps). Short runs, but
#: long enough that switched_process and hybrid_arm cross a fault onset after the start. The
#: files are the shipped scenarios (`scenario_file`), so an installed wheel finds them too.
BENCHMARK_SET: dict[str, tuple[str, int]] = {
    "servo_network": ("scenarios/servo_network.yaml", 60),
    "switched_process": ("scenarios/switched_process.yaml", 70),
    "fuzzy_pendulum": ("scenarios/fuzzy_pendulum.yaml", 30),
    "hybrid_arm": ("scenarios/hybrid_arm.yaml", 90),
    "kothare1996_angular": ("scenarios/validation/kothare1996_angular.yaml", 40),
    "kothare1996_constrained": ("scenarios/validation/kothare1996_constrained.yaml", 60),
}
SEED = 0
DEFAULT_REPEATS = 3
#: wall-clock budget (s) for the extra repeats of one (scenario, controller) pair: a slow
#: pair (fuzzy_pendulum's hftpc) is repeated only as often as fits, so the gate stays short
REPEAT_BUDGET_S = 12.0


def scenario_file(name: str, checkout: Path | None = None) -> Path:
    """The file of set member `name`: in `checkout` (a source tree, such as the reference's),
    else the shipped scenario of that name, found as `run` finds it (spec/shipped.py: the
    checkout's scenarios/ folder, or the copy inside an installed wheel)."""
    rel = Path(BENCHMARK_SET[name][0])
    if checkout is not None:
        return checkout / rel
    from hftpc_bench.spec.shipped import shipped_root

    return shipped_root("scenarios") / rel.relative_to("scenarios")


def select_scenarios(scenarios: Sequence[str] | None) -> list[str]:
    """The --scenarios names (comma lists or scenario files allowed), in the order given and
    once each; none: the whole set. A name outside the set is an InputError (exit 2)."""
    if not scenarios:
        return list(BENCHMARK_SET)
    names: list[str] = []
    for item in scenarios:
        for n in str(item).split(","):
            n = n.strip()
            if n.endswith(".yaml"):
                n = Path(n).stem
            if not n:
                continue
            if n not in BENCHMARK_SET:
                raise InputError(f"'{n}' is not in the regression set; known: "
                                 f"{', '.join(BENCHMARK_SET)}", key="--scenarios")
            if n not in names:
                names.append(n)
    if not names:
        raise InputError("no scenario named", key="--scenarios")
    return names
