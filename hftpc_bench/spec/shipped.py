"""The scenario and sweep files shipped with the package, by name."""

from __future__ import annotations

import difflib
from pathlib import Path

from hftpc_bench.errors import InputError


def shipped_root(kind: str = "scenarios") -> Path:
    """The folder of the shipped scenario (kind "scenarios") or sweep ("sweeps") files.

    A wheel carries the checkout's top-level folders inside the package (see pyproject.toml),
    found through importlib.resources; a source or editable install reads the checkout's
    top-level folder itself, the one source of the files."""
    from importlib.resources import files

    packaged = files("hftpc_bench") / kind
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / kind


def shipped_names(kind: str = "scenarios") -> dict[str, Path]:
    """Shipped files by name: the path under the folder without ``.yaml``
    (``hybrid_arm``, ``validation/kothare1996_angular``)."""
    root = shipped_root(kind)
    if not root.is_dir():
        return {}
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in sorted(root.rglob("*.yaml"))
            if p.name != "set.yaml"}  # a test set's manifest (scenarios/sets/<name>/set.yaml)


def resolve_shipped(arg: str | Path, kind: str = "scenarios") -> Path:
    """`arg` itself when it names an existing file (or looks like a path), else the shipped
    file of that name; an unknown name gets a did-you-mean and the list of names."""
    path = Path(arg)
    if path.exists() or path.suffix in (".yaml", ".yml"):
        return path
    names = shipped_names(kind)
    key = path.as_posix().removeprefix(f"{kind}/")
    if key in names:
        return names[key]
    by_stem = [p for name, p in names.items() if name.rsplit("/", 1)[-1] == key]
    if len(by_stem) == 1:  # "kothare1996_angular" for validation/kothare1996_angular
        return by_stem[0]
    close = difflib.get_close_matches(key, list(names), n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    known = ", ".join(names) or "none found"
    raise InputError(f"no such file, and no shipped {kind[:-1]} of that name{hint}; shipped: "
                     f"{known}", file=str(arg))



def shipped_scenarios() -> list[Path]:
    """Scenario files shipped with the package (relative to the working directory when it
    is the checkout, as the README's example paths are)."""
    cwd = Path.cwd()
    out = []
    for p in shipped_names("scenarios").values():
        try:
            out.append(p.relative_to(cwd))
        except ValueError:
            out.append(p)
    return out
