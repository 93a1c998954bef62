"""`python -m hftpc_bench`: the same command as `hftpc-bench`."""

from hftpc_bench.cli import main

main()
