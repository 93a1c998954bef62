"""Write the problems of a generated test set (scenarios/sets/random) as scenario files.

The set's problems are rebuilt from its `generate:` block (seed, count, size ranges) each
time the set is loaded (hftpc_bench/spec/testsets.py, `random_problem`); this script writes them
out so that one can be read, validated or run alone:

    python benchmarks/generate_random_set.py                     # -> results/random-set/
    python benchmarks/generate_random_set.py --set random --out /tmp/rs --seed 7 --count 60
    hftpc-bench run results/random-set/random_000.yaml

`--seed` / `--count` override the set file's values (a different family, same generator).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hftpc_bench.spec.testsets import GenerateIn, SetIn, generate_random_set, resolve_set
from hftpc_bench.spec.yaml_source import SourceDoc
from hftpc_bench.storage.run_dir import write_atomic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="random", help="test set name or set.yaml path")
    ap.add_argument("--out", type=Path, default=Path("results/random-set"))
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--count", type=int, default=None)
    args = ap.parse_args()
    path = resolve_set(args.set)
    st = SetIn.model_validate(SourceDoc.from_path(path).data)
    if st.generate is None:
        raise SystemExit(f"{path} has no 'generate:' block")
    gen = GenerateIn.model_validate({**st.generate.model_dump(),
                                     **({"seed": args.seed} if args.seed is not None else {}),
                                     **({"count": args.count} if args.count else {})})
    problems = generate_random_set(gen, tuple(st.controllers), str(path))
    args.out.mkdir(parents=True, exist_ok=True)
    for p in problems:
        head = f"# {p.provenance}; {p.tags}\n"
        write_atomic(args.out / f"{p.id}.yaml", head + p.text)
    print(f"{len(problems)} problems written to {args.out}")


if __name__ == "__main__":
    main()
