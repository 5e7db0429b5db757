"""Reading a scenario file's YAML: safe, without duplicate keys, with every key's line and column.

Numbers written as ``1e-3`` are numbers (plain PyYAML reads them as strings:
YAML 1.1 wants a dot).  ``locate`` gives an error the line and column of its
key, or of the nearest enclosing key the file has.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from cosim.errors import ScenarioError


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """Safe loading that refuses duplicate keys; libyaml's parser when PyYAML has it (a file of 200,000 points
    is read in seconds, not minutes)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.1 (PyYAML) reads 1e-3 as a string: it wants a dot (1.0e-3).  Numbers as people write them are floats.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


Positions = dict[str, tuple[int, int]]


def _positions(node: yaml.Node | None, path: str = "", into: Positions | None = None) -> Positions:
    """Key path (``references.x.terms[1].kind``) -> (line, column) of its key in the file, 1-based.

    Inside a list, only mappings are entered: no error names an element of a list in a list (a point's time),
    and a file of 200,000 points would pay for 400,000 positions.
    """
    into = {} if into is None else into
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = f"{path}.{key_node.value}" if path else str(key_node.value)
            into[key] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _positions(value_node, key, into)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            key = f"{path}[{i}]"
            into[key] = (item.start_mark.line + 1, item.start_mark.column + 1)
            if isinstance(item, yaml.MappingNode):
                _positions(item, key, into)
    return into


def locate(error: ScenarioError, positions: Positions) -> ScenarioError:
    """The error with the line and column of its key, or of the nearest enclosing key the file has."""
    key = error.key
    while key:
        if key in positions:
            return error.located(*positions[key])
        key = key.rsplit(".", 1)[0] if "." in key else key.split("[", 1)[0] if "[" in key else ""
    return error


def read_text(path: Path) -> str:
    """The file's text; a missing or unreadable file is a ScenarioError naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc}") from None


def parse_yaml(text: str, path: Path) -> tuple[Any, Positions]:
    """The YAML ``text`` of the file ``path`` (named in errors): its data and every key's position."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()             # parsed once: the data and every key's position come from it
        return (loader.construct_document(node) if node is not None else None), _positions(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(str(path), "", f"{where}invalid YAML: {problem}") from None
    finally:
        loader.dispose()
