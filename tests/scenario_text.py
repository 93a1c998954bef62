"""The minimal scenario document the tests build on: one copy (tests/spec/test_scenario.py,
the registry, variant, reblend and reliability tests append to or edit it)."""

from __future__ import annotations

import textwrap

#: a stable two-state, one-input plant with its weights, nothing else (the schema's defaults)
MINIMAL = textwrap.dedent("""\
    name: tiny
    Ts: 0.1
    steps: 20
    model:
      modes:
        - A: [[1.0, 0.1], [0.0, 0.9]]
          B: [[0.0], [0.1]]
          C: [[1.0, 0.0]]
      weights:
        Q0: [[1.0, 0.0], [0.0, 1.0]]
        R0: 1.0
    """)


def minimal_scenario(*, steps: int = 20, model_extra: str = "") -> str:
    """MINIMAL with another step count and lines appended to its `model:` section
    (indented two spaces, e.g. "  bounds: {u_max: [5.0]}\\n")."""
    return MINIMAL.replace("steps: 20\n", f"steps: {steps}\n", 1) + model_extra
