"""Labelled controller variants: `controllers.<label>: {base: <registered controller>, ...}`.

A variant is a registered controller run under its own label with its own settings: the
base's settings as the file gives them (its `controllers.<base>` section, else its
defaults) with the variant's keys on top, validated by the base's Settings model. The label
is the controller's name everywhere after this (tables, steps.parquet, summary.json).

    controllers:
      run: [hftpc, qp-mpc, qp-mpc-plain]
      qp-mpc-plain: {base: qp-mpc, fault_accommodation: none}

Refused (exit 2, file/key/line): an unknown base (with a did-you-mean), a base that is
itself a variant, a label that is a registered controller's name or section key, a label
that cannot name a file, an unknown setting of the base (with a did-you-mean).
"""

from __future__ import annotations

import difflib
from typing import Any

from pydantic import ValidationError

from hftpc_bench.controllers.settings import ControllerSettings
from hftpc_bench.spec.yaml_source import SourceDoc

BASE_KEY = "base"


def _registered_keys() -> dict[str, str]:
    """Every section key of a registered controller -> its name (qp_mpc -> qp-mpc)."""
    from hftpc_bench.controllers.registry import entries

    return {key: e.name for e in entries().values() for key in e.section_keys}


def split_variants(doc: SourceDoc) -> tuple[Any, dict[str, dict]]:
    """(the document's data without the variant sections, {label: its raw section}).

    A variant section is a `controllers:` key that carries `base:`; a registered
    controller's own section that carries `base:` is refused here (a label must be new)."""
    data = doc.data
    section = data.get("controllers") if isinstance(data, dict) else None
    if not isinstance(section, dict):
        return data, {}
    registered = _registered_keys()
    raw: dict[str, dict] = {}
    for key, value in section.items():
        if not (isinstance(value, dict) and BASE_KEY in value):
            continue
        if key in ("run", "compare"):
            raise doc.error(f"'{key}' is a key of `controllers:` itself (a variant needs a "
                            "label of its own)", ("controllers", key))
        if key in registered:
            raise doc.error(f"'{key}' is the name of a registered controller "
                            f"({registered[key]}); a labelled variant needs a label of its "
                            f"own (e.g. '{registered[key]}-plain')", ("controllers", key))
        raw[str(key)] = value
    if not raw:
        return data, {}
    rest = {k: v for k, v in section.items() if k not in raw}
    return {**data, "controllers": rest}, raw


def build_variants(doc: SourceDoc, raw: dict[str, dict],
                   settings: dict[str, ControllerSettings]) -> dict[str, tuple[str, Any]]:
    """{label: (base name, validated Settings)} of the raw variant sections; `settings`:
    every registered controller's validated Settings (the base's come from there)."""
    from hftpc_bench.controllers.registry import entries, unknown_message
    from hftpc_bench.spec.schema import check_run_name

    registered = _registered_keys()
    out: dict[str, tuple[str, Any]] = {}
    for label, section in raw.items():
        path = ("controllers", label)
        try:
            check_run_name(label)
        except ValueError as exc:
            raise doc.error(f"variant label '{label}': {exc}", path) from None
        base = section[BASE_KEY]
        if not isinstance(base, str):
            raise doc.error(f"'base' names a registered controller (got {base!r})",
                            path + (BASE_KEY,))
        if base in raw:
            of = raw[base].get(BASE_KEY)
            raise doc.error(f"base '{base}' is itself a variant (of '{of}'); a variant's base "
                            f"must be a registered controller: make '{label}' a variant of "
                            f"'{of}' with the settings it needs", path + (BASE_KEY,))
        if base not in registered:
            raise doc.error(unknown_message(base), path + (BASE_KEY,))
        name = registered[base]
        model = entries()[name].settings
        own = {k: v for k, v in section.items() if k != BASE_KEY}
        merged = {**settings[name].model_dump(), **own}
        try:
            out[label] = (name, model.model_validate(merged))
        except ValidationError as exc:
            raise _setting_error(doc, exc, path, name, model) from None
    return out


def _setting_error(doc: SourceDoc, exc: ValidationError, path: tuple, base: str,
                   model: type[ControllerSettings]):
    err = exc.errors()[0]
    loc = tuple(err["loc"])
    key = str(loc[0]) if loc else ""
    if err["type"] == "extra_forbidden":
        close = difflib.get_close_matches(key, sorted(model.model_fields), n=1, cutoff=0.6)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        msg = (f"unknown setting '{key}' of controller '{base}'{hint}; a variant takes "
               f"'base' and {base}'s settings")
    else:
        got = err.get("input")
        msg = str(err["msg"]).removeprefix("Value error, ")
        if not isinstance(got, (dict, list)):
            msg += f" (got {got!r})"
    return doc.error(msg, path + loc)
