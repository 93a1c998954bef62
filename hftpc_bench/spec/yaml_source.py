"""Load YAML keeping the line of every key, so errors can name file, key path and line."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml

from hftpc_bench.errors import ScenarioError

KeyPath = tuple  # of str | int


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one)."""


#: more values than this (after expanding aliases) is not a scenario but an alias bomb
MAX_NODES = 200_000


def _walk(node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int],
          state: dict | None = None) -> None:
    """Record the line of every key path; reject duplicate and non-scalar keys, recursive
    aliases and documents that expand to more than MAX_NODES values."""
    state = {"count": 0, "active": set()} if state is None else state
    state["count"] += 1
    if state["count"] > MAX_NODES:
        raise ScenarioError(f"the document expands to more than {MAX_NODES} values (a list "
                            "that long, or YAML aliases repeating values); a scenario or a "
                            "sweep is far smaller (a long sweep axis: a random axis with "
                            "'count:')", key=format_path(path),
                            line=node.start_mark.line + 1)
    if id(node) in state["active"]:
        raise ScenarioError("a YAML alias refers to the value that contains it (recursive "
                            "anchor)", key=format_path(path), line=node.start_mark.line + 1)
    lines[path] = node.start_mark.line + 1
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
        state["active"].add(id(node))
    if isinstance(node, yaml.MappingNode):
        seen: set = set()
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise ScenarioError("a key must be a plain name, not a list or a mapping",
                                    key=format_path(path), line=key_node.start_mark.line + 1)
            key = key_node.value
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise ScenarioError("YAML merge keys ('<<: *anchor') are not supported in a "
                                    "scenario; write the keys out (an alias of a whole value, "
                                    "'key: *anchor', works)", key=format_path(path + (key,)),
                                    line=key_node.start_mark.line + 1)
            if key_node.tag != "tag:yaml.org,2002:str":
                raise ScenarioError(f"a key must be a name (text), but YAML reads {key!r} as "
                                    f"type {key_node.tag.rsplit(':', 1)[-1]}; quote it",
                                    key=format_path(path + (key,)),
                                    line=key_node.start_mark.line + 1)
            if key in seen:
                raise ScenarioError("duplicate key", key=format_path(path + (key,)),
                                    line=key_node.start_mark.line + 1)
            seen.add(key)
            lines[path + (key,)] = key_node.start_mark.line + 1
            _walk(value_node, path + (key,), lines, state)
            lines[path + (key,)] = key_node.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, path + (i,), lines, state)
    state["active"].discard(id(node))


def _yaml_problem(exc: yaml.YAMLError) -> tuple[str, int | None]:
    """One line of text and the line number of a PyYAML error."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        parts = [p for p in (exc.context, exc.problem) if p]
        return "; ".join(parts) or str(exc).splitlines()[0], (mark.line + 1 if mark else None)
    return " ".join(str(exc).split()), None


def format_path(path: KeyPath) -> str:
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(document)"


MAX_FILE_BYTES = 8 * 2**20  # a scenario or sweep file is small; an n = 200 model is ~0.5 MB


def read_text_file(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """UTF-8 text of a regular file of at most `limit` bytes. A FIFO would block the read
    forever and /dev/zero never ends, so anything but a regular file is refused first (opened
    non-blocking, checked with fstat) and the read stops after `limit` bytes."""
    if Path(path).is_dir():
        raise IsADirectoryError(21, "Is a directory", str(path))
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(f"not a regular file: {path}")
        raw = fh.read(limit + 1)
    if len(raw) > limit:
        raise OSError(f"the file is larger than {limit // 2**20} MB; a scenario is far smaller")
    return raw.decode("utf-8")


#: more comma-separated values than this are refused before YAML parses them (a sweep axis
#: of 200 000 values took 28 s to reach the MAX_NODES check)
MAX_FLOW_VALUES = 100_000


class SourceDoc:
    """A parsed YAML document with the line of every key path."""

    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.text = text
        if text.count(",") > MAX_FLOW_VALUES:  # refused before parsing (seconds per 10^5)
            raise ScenarioError(f"the document lists more than {MAX_FLOW_VALUES} values (a "
                                "list that long); a scenario or a sweep is far smaller (a "
                                "long sweep axis: a random axis with 'count:')", file=file)
        try:
            node = yaml.compose(text, Loader=_UniqueKeyLoader)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            line = mark.line + 1 if mark else None
            problem = exc.problem or str(exc)
            raise ScenarioError(f"YAML syntax error: {problem}", file=file, line=line) from None
        except yaml.reader.ReaderError as exc:  # a character YAML does not accept (binary)
            line = text.count("\n", 0, exc.position) + 1 if isinstance(exc.position, int) \
                else None
            raise ScenarioError(f"YAML syntax error: unacceptable character #x{exc.character:04x}"
                                f" ({exc.reason})" if isinstance(exc.character, int) else
                                f"YAML syntax error: {_yaml_problem(exc)[0]}",
                                file=file, line=line) from None
        except yaml.YAMLError as exc:
            raise ScenarioError(f"YAML syntax error: {_yaml_problem(exc)[0]}",
                                file=file) from None
        except RecursionError:
            raise ScenarioError("the document is nested too deeply", file=file) from None
        self.lines: dict[KeyPath, int] = {}
        if node is None:
            raise ScenarioError("the file is empty", file=file)
        try:
            _walk(node, (), self.lines)
        except RecursionError:
            raise ScenarioError("the document is nested too deeply", file=file) from None
        except ScenarioError as exc:  # _walk does not know the file
            raise ScenarioError(exc.detail, file=file, key=exc.key, line=exc.line) from None
        loader = _UniqueKeyLoader("")  # constructs the composed nodes: the text is parsed once
        try:
            self.data: Any = loader.construct_document(node)
        except yaml.YAMLError as exc:  # a tag SafeLoader does not construct (e.g. !!python/…)
            problem, line = _yaml_problem(exc)
            raise ScenarioError(f"YAML error: {problem}", file=file, line=line) from None
        except (ValueError, TypeError, OverflowError) as exc:  # e.g. `!!int abc`
            raise ScenarioError(f"YAML error: a tagged value cannot be read ({exc})",
                                file=file) from None
        except RecursionError:  # pragma: no cover - _walk has the same depth
            raise ScenarioError("the document is nested too deeply", file=file) from None
        finally:
            loader.dispose()

    @classmethod
    def from_path(cls, path: str | Path) -> SourceDoc:
        try:
            text = read_text_file(path)
        except FileNotFoundError:
            other = Path(path).with_suffix({".yml": ".yaml", ".yaml": ".yml"}.get(
                Path(path).suffix, Path(path).suffix))
            hint = f" (did you mean '{other}'?)" if other != Path(path) and other.is_file() \
                else ""
            raise ScenarioError("no such file" + hint, file=str(path)) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"cannot read the file ({exc})", file=str(path)) from None
        return cls(text, str(path))

    def line_of(self, path: KeyPath) -> int | None:
        """Line of the deepest prefix of `path` that exists in the document."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get(())

    def error(self, message: str, path: KeyPath, cls=ScenarioError) -> ScenarioError:
        return cls(message, file=self.file, key=format_path(tuple(path)), line=self.line_of(path))
