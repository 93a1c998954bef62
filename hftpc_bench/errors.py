"""The exception tree. Each class maps to one CLI exit code, so callers never parse messages."""

from __future__ import annotations


class HftpcError(Exception):
    """Base of every error this package raises on purpose."""

    exit_code = 3


class InputError(HftpcError):
    """Invalid user input: YAML, schema, dimensions, unknown names. Exit code 2."""

    exit_code = 2

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None,
                 line: int | None = None) -> None:
        self.file = file
        self.key = key
        self.line = line
        self.detail = message
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file) + (f":{self.line}" if self.line else ""))
        if self.key:
            where.append(f"key '{self.key}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.detail}" if prefix else self.detail


class ScenarioError(InputError):
    """A scenario file that cannot be turned into a consistent model."""


class DimensionError(ScenarioError):
    """Matrices whose shapes do not fit together (python-control's ControlDimension)."""


class UnknownNameError(InputError):
    """An unknown controller, solver or plant name; the message lists the known ones."""


class DesignError(HftpcError):
    """A controller cannot be designed for this model (e.g. infeasible LMI at design time)."""

    exit_code = 3


class RunFailedError(HftpcError):
    """The run itself could not be carried out (nothing could run). Exit code 3."""

    exit_code = 3


class UnknownStatusError(HftpcError, ValueError):
    """A step status word that is not a `StepStatus` (evaluation/statuses.py): a plugin's own
    word, or a steps.parquet of another version. Never counted silently. Exit code 3."""

    exit_code = 3


class NoBaselineError(InputError):
    """`regress` has no usable baseline. Exit code 2."""


class RegressionFound(HftpcError):
    """`regress` found a regression. Exit code 1."""

    exit_code = 1
