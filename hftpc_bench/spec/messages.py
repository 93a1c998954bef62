"""Validation errors as one sentence at the YAML key path (file, key, line), with
did-you-mean hints from the known keys (the schema's and every registered controller's)."""

from __future__ import annotations

import difflib
from typing import Annotated, Any

from pydantic import BaseModel, TypeAdapter, ValidationError

from hftpc_bench.errors import InputError, ScenarioError
from hftpc_bench.spec import schema as S
from hftpc_bench.spec.yaml_source import SourceDoc

_TYPE_WORDS = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true/false"}
_TYPE_MESSAGES = {"model_type": "expected a mapping", "dict_type": "expected a mapping",
                  "list_type": "expected a list", "string_type": "expected a string",
                  "finite_number": "expected a finite number (not .nan or .inf)"}



def _is_branch_tag(part: Any) -> bool:
    """A union branch or validator name that pydantic puts into `loc` (not a key of the file)."""
    return isinstance(part, str) and ("[" in part or part in _TYPE_WORDS
                                      or (part[:1].isupper() and part.endswith("In")))


def _clean_loc(data: Any, loc: tuple) -> tuple[tuple, int | None, str | None]:
    """The key path of `loc` in the document; where (and which) the first branch tag was."""
    path: list = []
    node, present = data, True
    tag_at, tag = None, None
    for part in loc:
        key = part
        if isinstance(part, str) and isinstance(node, dict) and part not in node:
            key = section_key(node, part)  # the file may use either spelling
        if present and isinstance(node, dict) and key in node:
            node = node[key]
            path.append(key if isinstance(key, str) else str(key))  # as the YAML text has it
        elif (present and isinstance(node, list) and isinstance(key, int)
              and 0 <= key < len(node)):
            node = node[key]
            path.append(key)
        elif _is_branch_tag(part):
            if tag_at is None:
                tag_at, tag = len(path), part
        else:
            path.append(key)
            present = False
    return tuple(path), tag_at, tag


def _branch_word(tag: str | None) -> str:
    if tag is None:
        return "a value"
    if tag.startswith("list["):
        return "a list"
    return _TYPE_WORDS.get(tag, "a mapping")


def _got(value: Any) -> str:
    if isinstance(value, dict):
        return " (got a mapping)"
    if isinstance(value, list):
        return " (got a list)"
    return "" if value is None else f" (got {short_repr(value)})"


def short_repr(value: Any, limit: int = 80) -> str:
    """repr(value), cut to `limit` characters: a 7 MB string is never echoed into a message."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit - 30]}... ({len(text)} characters)"


def pydantic_error(doc: SourceDoc, exc: ValidationError) -> ScenarioError:
    """The first validation error as one sentence at its key path (union branches folded)."""
    errors = exc.errors()
    cleaned = [_clean_loc(doc.data, tuple(e["loc"])) for e in errors]
    err, (path, tag_at, _) = errors[0], cleaned[0]
    if tag_at is not None:  # a union: report the branch that got furthest, or all branches
        root = path[:tag_at]
        group = [(e, c) for e, c in zip(errors, cleaned, strict=True)
                 if c[1] == tag_at and c[0][:tag_at] == root]
        err, (path, _, _) = max(group, key=lambda ec: len(ec[1][0]))
        if len(path) == len(root):
            words = list(dict.fromkeys(_branch_word(c[2]) for _, c in group))
            return doc.error("expected " + " or ".join(words) + _got(err.get("input")), path)
    msg = str(err["msg"])
    if err["type"] == "extra_forbidden" and len(path) == 2 and path[0] == "controllers":
        from hftpc_bench.controllers.registry import unknown_message

        msg = unknown_message(str(path[-1])) + ("; the section also takes 'run' and labelled "
                                                "variants ('<label>: {base: <controller>, "
                                                "...}')")
    elif err["type"] == "extra_forbidden":
        msg = f"unknown key '{path[-1]}'" + _did_you_mean(path)
    elif err["type"] == "missing":
        msg = f"missing required key '{path[-1]}'"
        typo = _typo_of_missing(doc.data, path)
        if typo:  # point at the typo's line
            return doc.error(f"{msg}; found '{typo}': did you mean '{path[-1]}'?",
                             (*path[:-1], typo))
    else:
        msg = _TYPE_MESSAGES.get(err["type"], msg.removeprefix("Value error, "))
        got = err.get("input")
        if not isinstance(got, (dict, list)) or err["type"].endswith(("_type", "_parsing")):
            msg += _got(got)
    return doc.error(msg, path)



def known_keys() -> set[str]:
    """Every key the schema knows: the static *In models' fields, every registered
    controller's section keys and Settings fields."""
    from hftpc_bench.controllers.registry import entries

    models = (S.ScenarioIn, S.ModelIn, S.ModeIn, S.PlantIn, S.ControllersBaseIn, S.ObserverIn,
              S.FaultIn, S.ReferenceIn, S.SwitchingIn, S.MetricsIn, S.BoundsIn, S.WeightsIn,
              S.DelayIn, S.InitialIn, S.NoiseIn, S.SignalsIn, S.UncertaintyIn)
    keys = {f for m in models for f in m.model_fields}
    for e in entries().values():
        keys |= set(e.section_keys) | set(e.settings.model_fields)
    return keys


def section_key(node: dict, part: str) -> str:
    """The spelling of controller section `part` that the file uses (qp_mpc or qp-mpc)."""
    from hftpc_bench.controllers.registry import entries

    for e in entries().values():
        if part in e.section_keys:
            return next((k for k in e.section_keys if k in node), part)
    return part


def _typo_of_missing(data: Any, path: tuple) -> str | None:
    """A key beside the missing one that looks like a typo of it (`stepz:` for `steps`)."""
    for part in path[:-1]:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    if not isinstance(data, dict):
        return None
    known = known_keys()
    strays = [str(k) for k in data if str(k) not in known]
    close = difflib.get_close_matches(str(path[-1]), strays, n=1, cutoff=0.75)
    if close:
        return close[0]
    # short keys: one letter off is most of the word (Qo for Q0, r0 for R0)
    folded = [s for s in strays if _fold(s) == _fold(str(path[-1]))]
    close = folded or difflib.get_close_matches(str(path[-1]), strays, n=1, cutoff=0.5)
    return close[0] if close else None


def _fold(key: str) -> str:
    """A key with its look-alike characters folded (case, o/0, l/1, - and _)."""
    return key.lower().translate(str.maketrans({"o": "0", "l": "1", "i": "1", "-": "_"}))


def _did_you_mean(path: tuple) -> str:
    key = str(path[-1])
    close = difflib.get_close_matches(key, sorted(known_keys()), n=1, cutoff=0.75)
    return f" (did you mean '{close[0]}'?)" if close else ""



def schema_check(model: type[BaseModel], field: str, value: Any, key: str) -> None:
    """A command-line override checked by the same schema field as the file's value."""
    info = model.model_fields[field]
    try:
        kind = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
        TypeAdapter(kind).validate_python(value)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(f"{str(err['msg']).removeprefix('Value error, ')} (got "
                         f"{short_repr(value)}; "
                         f"the file's key '{field}' has the same limit)", key=key) from None

