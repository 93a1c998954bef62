"""How `hftpc-bench ... --help` reads: click-style value names, examples and exit codes.

Recent typer prints an option's Python type (`--plugin <list[Path]>`), a type beside flags,
and a required argument as `{scenario}` in the usage line. A user reads none of those, so
options show click's own value names (PATH, INTEGER, TEXT, FLOAT),
flags show none, arguments read SCENARIO (or [SCENARIO]); an explicit `metavar=` still wins.
Each command's help ends with examples and the exit codes (one table here, not in cli.py).
"""

from __future__ import annotations

from typing import Any

EXIT_CODES = ("Exit codes: 0 ok; 1 regression found (regress); 2 invalid input (the file, key "
              "and line are named); 3 the run failed or was interrupted.")

#: command -> examples shown at the end of its --help
EXAMPLES = {
    "run": ["hftpc-bench run hybrid_arm", "hftpc-bench run hybrid_arm --steps 200 --no-plots",
            "hftpc-bench run scenarios/fuzzy_pendulum.yaml -c hftpc --json > run.json"],
    "validate": ["hftpc-bench validate scenarios/*.yaml"],
    "list": ["hftpc-bench list"],
    "report": ["hftpc-bench report results/hybrid_arm-20260101T120000",
               "hftpc-bench report results/sweep-arm_fault_grid --no-plots"],
    "compare": ["hftpc-bench compare results/run-a results/run-b"],
    "sweep": ["hftpc-bench sweep arm_fault_grid --workers 2",
              "hftpc-bench sweep sweeps/arm_fault_grid.yaml --resume"],
    "suite": ["hftpc-bench suite literature", "hftpc-bench suite seed -c hftpc,qp-mpc"],
    "regress": ["hftpc-bench regress", "hftpc-bench regress --update --reason 'first baseline'"],
}


def _epilog(name: str) -> str:
    # rich markup: a blank line separates paragraphs; \b keeps plain click's line breaks
    lines = [f"  {e}" for e in EXAMPLES.get(name, [])]
    text = ("Examples:\n\n" + "\n\n".join(lines) + "\n\n") if lines else ""
    return text + EXIT_CODES


def add_epilogs(app: Any) -> None:
    """Examples and exit codes under every command's help, and the exit codes under the
    top-level one."""
    app.info.epilog = EXIT_CODES
    for info in app.registered_commands:
        name = info.name or (info.callback.__name__.removesuffix("_cmd").replace("_", "-")
                             if info.callback else "")
        if info.epilog is None:
            info.epilog = _epilog(name)


def readable_value_names() -> None:
    """Patch typer's displayed value names once (see the module docstring)."""
    try:
        from typer.core import TyperArgument, TyperOption
    except ImportError:  # pragma: no cover - typer's layout changed
        return
    if getattr(TyperOption, "_hftpc_readable", False):
        return

    names = {"str": "TEXT", "int": "INTEGER", "float": "FLOAT", "bool": "BOOLEAN",
             "path": "PATH", "file": "FILE", "directory": "DIR"}

    def value_name(param: Any, ctx: Any) -> str:
        label = str(param.display_type(ctx) or "").strip("<>")  # e.g. "list[Path]", "int"
        label = label.removeprefix("list[").removesuffix("]")  # repeatable: its help says so
        shown = "|".join(names.get(p.lower(), p.upper()) for p in label.split("|"))
        return shown or "VALUE"

    def display_type_rich(self: Any, ctx: Any) -> str | None:
        if getattr(self, "is_flag", False) or getattr(self, "count", False):
            return None
        return self.metavar if self.metavar is not None else value_name(self, ctx)

    def usage_name(self: Any) -> str:
        name = self.metavar if self.metavar is not None else str(self.name).upper()
        name = name if self.required else f"[{name}]"
        return name + ("..." if self.nargs != 1 else "")

    def rich_name(self: Any) -> str:
        name = self.metavar if self.metavar is not None else str(self.name).upper()
        return name + ("..." if self.metavar is None and self.nargs != 1 else "")

    TyperOption.display_type_rich = display_type_rich
    if hasattr(TyperArgument, "_usage_display_name"):
        TyperArgument._usage_display_name = usage_name
    if hasattr(TyperArgument, "_rich_display_name"):
        TyperArgument._rich_display_name = rich_name
    if hasattr(TyperArgument, "display_type_rich"):
        TyperArgument.display_type_rich = lambda self, ctx: None  # the name says it
    TyperOption._hftpc_readable = True
