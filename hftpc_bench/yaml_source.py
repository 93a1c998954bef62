"""Load YAML keeping the line of every key, so errors can name file, key path and line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .errors import ScenarioError

KeyPath = tuple  # of str | int


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one)."""


def _walk(node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int]) -> None:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        seen: set = set()
        for key_node, value_node in node.value:
            key = key_node.value
            if key in seen:
                raise ScenarioError("duplicate key", key=format_path(path + (key,)),
                                    line=key_node.start_mark.line + 1)
            seen.add(key)
            lines[path + (key,)] = key_node.start_mark.line + 1
            _walk(value_node, path + (key,), lines)
            lines[path + (key,)] = key_node.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, path + (i,), lines)


def format_path(path: KeyPath) -> str:
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(document)"


class SourceDoc:
    """A parsed YAML document with the line of every key path."""

    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.text = text
        try:
            node = yaml.compose(text, Loader=_UniqueKeyLoader)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            line = mark.line + 1 if mark else None
            problem = exc.problem or str(exc)
            raise ScenarioError(f"YAML syntax error: {problem}", file=file, line=line) from None
        except yaml.YAMLError as exc:
            raise ScenarioError(f"YAML syntax error: {exc}", file=file) from None
        self.lines: dict[KeyPath, int] = {}
        if node is None:
            raise ScenarioError("the file is empty", file=file)
        _walk(node, (), self.lines)
        try:
            self.data: Any = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (SafeLoader)
        except yaml.YAMLError as exc:  # pragma: no cover - compose already parsed it
            raise ScenarioError(f"YAML error: {exc}", file=file) from None

    @classmethod
    def from_path(cls, path: str | Path) -> SourceDoc:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ScenarioError("no such file", file=str(path)) from None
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
