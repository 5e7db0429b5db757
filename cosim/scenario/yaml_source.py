"""Reading a scenario file's YAML: safe, bounded, without duplicate keys, with every key's line and column.

The file is read through ``input_limits.read_bounded`` (a regular file, within ``scenario_bytes``) and its
document bounded with its aliases followed (``yaml_nodes``), before anything is built from it.

Numbers written as ``1e-3`` are numbers (plain PyYAML reads them as strings:
YAML 1.1 wants a dot).  ``locate`` gives an error the line and column of its
key, or of the nearest enclosing key the file has.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any

import yaml

from cosim.errors import ScenarioError
from cosim.input_limits import InputRefused, current, excerpt, raise_hint, read_bounded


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
    """The file's text (within ``input_limits``' ``scenario_bytes``, newlines as Python reads a text file); a
    missing, unreadable, oversized or not regular file is a ScenarioError naming it."""
    try:
        data = read_bounded(path, "scenario_bytes")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", "file not found") from None
    except InputRefused as exc:
        raise ScenarioError(str(path), "", f"the file {exc.reason}") from None
    except OSError as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc.strerror or exc}") from None
    try:
        return io.TextIOWrapper(io.BytesIO(data), encoding="utf-8").read()
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc}") from None


#: how deep a document may nest mappings and lists (the scenario format needs 6; Python's own recursion, which
#: builds the data, would fail past about 250)
MAX_DEPTH = 100


def document_problem(root: yaml.Node, limit: int) -> tuple[yaml.Node, str] | None:
    """What keeps the document ``root`` from being built, and the node where it shows, or None: more than
    ``limit`` nodes with every alias followed (each node counted once per place it stands, a shared node's count
    kept, so the count costs what the file is long, not what it expands to), more than ``MAX_DEPTH`` levels, or
    an alias inside the node it names (the document would contain itself)."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()          # the nodes being counted: the path from the root to the present one
    stack: list[tuple[yaml.Node, int, bool]] = [(root, 1, False)]
    while stack:
        node, depth, children_done = stack.pop()
        if children_done:
            open_nodes.discard(id(node))
            sizes[id(node)] = size = 1 + sum(sizes[id(child)] for child in _children(node))
            if size > limit:
                return node, (f"the document has more than {limit:,} nodes, its aliases followed (yaml_nodes; "
                              f"{raise_hint('yaml_nodes')})")
            continue
        if id(node) in sizes:
            continue
        if depth > MAX_DEPTH:
            return node, f"the document nests mappings and lists more than {MAX_DEPTH} levels deep"
        open_nodes.add(id(node))
        stack.append((node, depth, True))
        for child in _children(node):
            if id(child) in open_nodes:
                return node, "an alias stands inside the node it names: the document would contain itself"
            if id(child) not in sizes:
                stack.append((child, depth + 1, False))
    return None


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return list(node.value) if isinstance(node, yaml.SequenceNode) else []


def parse_yaml(text: str, path: Path) -> tuple[Any, Positions]:
    """The YAML ``text`` of the file ``path`` (named in errors): its data and every key's position.

    The document is composed first and checked (``document_problem``): a small file whose aliases expand it a
    billion times, one that contains itself or nests too deep is refused at its line, before anything is built
    from it."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()             # parsed once: the data and every key's position come from it
        if node is None:
            return None, {}
        problem = document_problem(node, current().yaml_nodes)
        if problem is not None:
            at, message = problem
            raise ScenarioError(str(path), "", f"line {at.start_mark.line + 1}, column {at.start_mark.column + 1}: "
                                               f"{message}")
        return loader.construct_document(node), _positions(node)
    except yaml.YAMLError as exc:
        raise ScenarioError(str(path), "", f"{_where(exc, text)}invalid YAML: {_problem(exc)}") from None
    finally:
        loader.dispose()


def _where(error: yaml.YAMLError, text: str) -> str:
    """``line L, column C: `` of a YAML error (a reader's error has a position in the text instead of a mark)."""
    mark = getattr(error, "problem_mark", None)
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: "
    position = getattr(error, "position", None)
    if isinstance(position, int):
        before = text[:position]
        return f"line {before.count(chr(10)) + 1}, column {position - before.rfind(chr(10))}: "
    return ""


def _problem(error: yaml.YAMLError) -> str:
    """What is wrong, on one line (a reader's error names the character it cannot accept)."""
    if isinstance(error, yaml.reader.ReaderError):
        character = error.character if isinstance(error.character, str) else chr(error.character)
        return f"character {excerpt(character)!s} (#x{ord(character):04x}): {error.reason}"
    return " ".join((getattr(error, "problem", None) or str(error)).split())
