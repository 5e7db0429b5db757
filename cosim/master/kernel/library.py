"""The compiled step loop (``step_block.c``), loaded with ctypes, and the structures and constants it shares.

``pip install`` builds the library beside this file (``setup.py``; optional, so an install without a C
compiler goes on without it).  ``COSIM_COMPILED_STEPS=0`` in the environment leaves it unused: the master
then steps in Python, with the same numbers.

What C and Python share is declared once, in ``step_block.c``: each structure's fields (their names and kinds)
and the constants.  The library exports them (``cosim_step_block_fields``, ``cosim_step_block_constants``), and
this module builds its ctypes structures from that table (``Layout``), field by field, in the C order; the kind
of each field gives its ctypes type.  A library is used only if it was built from the ``step_block.c`` beside it
(the SHA-256 it carries), every field's kind is one this module knows, and every field's offset and size, and
every structure's size, are those ctypes gives them: otherwise it is refused, with the first mismatch named.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

#: the environment variable that turns the compiled loop off (``0``)
SWITCH = "COSIM_COMPILED_STEPS"
_NAME = "_step_block"
#: the source the library must have been built from
SOURCE = Path(__file__).with_name("step_block.c")

c_int64, c_double, c_void_p = ctypes.c_int64, ctypes.c_double, ctypes.c_void_p
_int64s, _doubles = ctypes.POINTER(c_int64), ctypes.POINTER(c_double)

#: the shared structures, in the order a structure's pointer needs another: its Python name by its C name
STRUCTURES = {"statistics": "Statistics", "recorded": "Recorded", "instance": "Instance", "plan": "Plan",
              "outcome": "Outcome"}
#: a field's kind (``step_block.c``'s ``CTYPE_`` macros) -> its ctypes type (a structure's pointer by its C name)
KINDS: dict[str, Any] = {
    "I64": c_int64, "F64": c_double, "U32": ctypes.c_uint, "VOID": c_void_p, "HEARTBEAT": c_void_p,
    "SET_REAL": c_void_p, "DO_STEP": c_void_p, "GET_REAL": c_void_p, "P_I64": _int64s, "P_VOLATILE_I64": _int64s,
    "P_F64": _doubles, "P_U32": ctypes.POINTER(ctypes.c_uint), "P_STATISTICS": "statistics",
    "P_INSTANCE": "instance", "P_RECORDED": "recorded"}


class _Field(ctypes.Structure):
    _fields_ = [("structure", ctypes.c_char_p), ("name", ctypes.c_char_p), ("kind", ctypes.c_char_p),
                ("offset", c_int64), ("size", c_int64)]


class _Constant(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("value", c_int64)]


@dataclass(frozen=True)
class FieldLayout:
    """One field of a shared structure as the C compiler laid it out."""

    structure: str
    name: str
    kind: str
    offset: int
    size: int


#: the FMI functions a block calls, by their constant's name: ``Layout.FUNCTIONS`` holds them by the code
#: ``struct statistics`` and ``struct outcome`` give them
FUNCTION_CONSTANTS = {"FUNCTION_SET_REAL": "fmi2SetReal", "FUNCTION_DO_STEP": "fmi2DoStep",
                      "FUNCTION_GET_REAL": "fmi2GetReal"}
#: the outcome kinds of a block
OUTCOME_CONSTANTS = ("DONE", "STOPPED", "FAILED", "ROW_FAILED", "DIVERGED")


class Layout(SimpleNamespace):
    """The shared structures as ctypes classes (``Statistics``, ``Recorded``, ``Instance``, ``Plan``, ``Outcome``)
    and the constants (``DONE`` ... ``DIVERGED``, ``FUNCTIONS``), built from the library's own table."""


def build_layout(fields: list[FieldLayout], sizes: dict[str, int], constants: dict[str, int]) -> Layout | str:
    """The ctypes structures of ``fields`` (in their C order), or why they cannot be the C structures: an unknown
    kind, or an offset or size that ctypes gives otherwise than the C compiler did."""
    classes = {c: type(python, (ctypes.Structure,), {}) for c, python in STRUCTURES.items()}
    by_structure: dict[str, list[FieldLayout]] = {c: [] for c in STRUCTURES}
    for field in fields:
        if field.structure not in by_structure:
            return f"struct {field.structure} is not one library.py knows ({', '.join(STRUCTURES)})"
        if field.kind not in KINDS:
            return f"struct {field.structure}, field {field.name}: kind {field.kind} is not one library.py knows"
        by_structure[field.structure].append(field)
    for structure in STRUCTURES:            # pointers first refer to the classes, complete or not
        members = by_structure[structure]
        if not members:
            return f"struct {structure}: the library declares no field of it"
        classes[structure]._fields_ = [
            (f.name, ctypes.POINTER(classes[KINDS[f.kind]]) if isinstance(KINDS[f.kind], str) else KINDS[f.kind])
            for f in members]
        for f in members:
            declared = getattr(classes[structure], f.name)
            if (declared.offset, declared.size) != (f.offset, f.size):
                return (f"struct {structure}, field {f.name}: the C compiler put it at byte {f.offset} ({f.size} "
                        f"bytes), ctypes at byte {declared.offset} ({declared.size} bytes)")
        if ctypes.sizeof(classes[structure]) != sizes.get(structure):
            return (f"struct {structure}: {sizes.get(structure)} bytes in C, {ctypes.sizeof(classes[structure])} "
                    f"in ctypes")
    missing = [name for name in (*OUTCOME_CONSTANTS, *FUNCTION_CONSTANTS) if name not in constants]
    if missing:
        return f"the library declares no constant {', '.join(missing)}"
    return Layout(**{STRUCTURES[c]: cls for c, cls in classes.items()},
                  **{name: constants[name] for name in OUTCOME_CONSTANTS},
                  FUNCTIONS={constants[key]: name for key, name in FUNCTION_CONSTANTS.items()})


def library_path() -> Path | None:
    """The built library beside this file, if ``pip install`` built it."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = Path(__file__).with_name(_NAME + suffix)
        if path.exists():
            return path
    return None


def step_block():
    """``cosim_step_block(plan, steps, outcome)``, or None: not built, or turned off (``unavailable``)."""
    return None if unavailable() is not None else _loaded()[0]


def layout() -> Layout:
    """The shared structures and constants of the loaded library (``unavailable`` must be None)."""
    return _loaded()[1]


def unavailable() -> str | None:
    """Why the compiled loop cannot be used in this process, or None."""
    if os.environ.get(SWITCH, "1") == "0":
        return f"{SWITCH}=0"
    return _loaded()[2]


def read_fields(library: ctypes.CDLL) -> tuple[list[FieldLayout], dict[str, int], dict[str, int]]:
    """The library's own table of the shared fields, each structure's size, and its constants."""
    fields_of, size_of, constants_of = (library.cosim_step_block_fields, library.cosim_step_block_size,
                                        library.cosim_step_block_constants)
    fields_of.argtypes, fields_of.restype = [], ctypes.POINTER(_Field)
    size_of.argtypes, size_of.restype = [ctypes.c_char_p], c_int64
    constants_of.argtypes, constants_of.restype = [], ctypes.POINTER(_Constant)
    table, fields = fields_of(), []
    for k in range(10_000):
        row = table[k]
        if row.structure is None:
            break
        fields.append(FieldLayout(row.structure.decode(), row.name.decode(), row.kind.decode(), row.offset, row.size))
    constants, rows = {}, constants_of()
    for k in range(10_000):
        if rows[k].name is None:
            break
        constants[rows[k].name.decode()] = rows[k].value
    return fields, {c: size_of(c.encode()) for c in STRUCTURES}, constants


@lru_cache(maxsize=1)
def _loaded():
    """(the loop's function, its layout, None), or (None, None, why not)."""
    path = library_path()
    if path is None:
        return None, None, f"not built ({Path(__file__).with_name(_NAME)}.*.so is missing: pip install compiles it)"
    try:
        library = ctypes.CDLL(str(path))
        source, function = library.cosim_step_block_source, library.cosim_step_block
        tables = read_fields(library)
    except (OSError, AttributeError) as exc:
        return None, None, f"{path.name} does not load: {exc}"
    source.argtypes, source.restype = [], ctypes.c_char_p
    built_from = source().decode("ascii", "replace")
    if SOURCE.exists() and built_from != hashlib.sha256(SOURCE.read_bytes()).hexdigest():
        return None, None, f"{path.name} was built from another step_block.c (pip install -e . builds it again)"
    shared = build_layout(*tables)
    if isinstance(shared, str):
        return None, None, f"{path.name}'s structures are not those ctypes lays out: {shared}"
    function.argtypes = [ctypes.POINTER(shared.Plan), c_int64, ctypes.POINTER(shared.Outcome)]
    function.restype = None
    return function, shared, None
