"""The compiled step loop (``step_block.c``), loaded with ctypes, and the structures and constants it shares.

``pip install`` builds the library beside this file (``setup.py``; optional, so an install without a C
compiler goes on without it).  ``COSIM_COMPILED_STEPS=0`` in the environment leaves it unused: the master
then steps in Python, with the same numbers.

What C and Python share is declared once, in ``step_block.c``: each structure's fields (their names and kinds)
and the constants.  The library exports them (``cosim_step_block_fields``, ``cosim_step_block_constants``), and
this module builds its ctypes structures from that table (``Layout``), field by field, in the C order; the kind
of each field gives its ctypes type.  A library is used only if it was built from the ``step_block.c`` beside it
(the SHA-256 it carries), every field's kind is one this module knows with the C type it knows it as, every
field's offset and size, and every structure's size, are those ctypes gives them, and the heartbeat's words are
``Heartbeat``'s: otherwise it is refused, with the first mismatch named.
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
#: a field's kind (``step_block.c``'s ``CTYPE_`` macros) -> its ctypes type (a structure's pointer by its C name),
#: and its C type as step_block.c spells it: a kind whose C type changed is refused, not read with the old type
KINDS: dict[str, tuple[Any, str]] = {
    "I64": (c_int64, "int64_t"), "F64": (c_double, "double"), "U32": (ctypes.c_uint, "unsigned int"),
    "VOID": (c_void_p, "void *"), "HEARTBEAT": (c_void_p, "struct heartbeat *"),
    "SET_REAL": (c_void_p, "set_real_f"), "DO_STEP": (c_void_p, "do_step_f"), "GET_REAL": (c_void_p, "get_real_f"),
    "P_I64": (_int64s, "int64_t *"), "P_VOLATILE_I64": (_int64s, "volatile int64_t *"),
    "P_F64": (_doubles, "double *"), "P_U32": (ctypes.POINTER(ctypes.c_uint), "unsigned int *"),
    "P_STATISTICS": ("statistics", "struct statistics *"), "P_INSTANCE": ("instance", "struct instance *"),
    "P_RECORDED": ("recorded", "struct recorded *")}


class _Field(ctypes.Structure):
    _fields_ = [("structure", ctypes.c_char_p), ("name", ctypes.c_char_p), ("kind", ctypes.c_char_p),
                ("c_type", ctypes.c_char_p), ("offset", c_int64), ("size", c_int64)]


class _Constant(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("value", c_int64)]


@dataclass(frozen=True)
class FieldLayout:
    """One field of a shared structure as the C compiler laid it out."""

    structure: str
    name: str
    kind: str
    c_type: str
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
    kind or one whose C type is not the one library.py reads it as, an offset or size that ctypes gives otherwise
    than the C compiler did, a heartbeat whose words are not ``Heartbeat``'s.  The classes take no attribute
    but their fields (``__slots__``): Python setting a field that C no longer has fails at once."""
    classes = {c: type(python, (ctypes.Structure,), {"__slots__": ()}) for c, python in STRUCTURES.items()}
    by_structure: dict[str, list[FieldLayout]] = {c: [] for c in (*STRUCTURES, "heartbeat")}
    for field in fields:
        if field.structure not in by_structure:
            return f"struct {field.structure} is not one library.py knows ({', '.join(by_structure)})"
        if field.kind not in KINDS:
            return f"struct {field.structure}, field {field.name}: kind {field.kind} is not one library.py knows"
        if KINDS[field.kind][1] != field.c_type:
            return (f"struct {field.structure}, field {field.name}: kind {field.kind} is {field.c_type} in C, "
                    f"{KINDS[field.kind][1]} to library.py")
        by_structure[field.structure].append(field)
    heartbeat = _heartbeat_problem(by_structure["heartbeat"])
    if heartbeat:
        return heartbeat
    for structure in STRUCTURES:            # pointers first refer to the classes, complete or not
        members = by_structure[structure]
        if not members:
            return f"struct {structure}: the library declares no field of it"
        classes[structure]._fields_ = [
            (f.name, ctypes.POINTER(classes[KINDS[f.kind][0]]) if isinstance(KINDS[f.kind][0], str)
             else KINDS[f.kind][0]) for f in members]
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


def _heartbeat_problem(fields: list[FieldLayout]) -> str | None:
    """Why the C heartbeat's words are not the first of ``Heartbeat`` (the same names, offsets, sizes), or None."""
    from cosim.master.fmi.heartbeat import Heartbeat

    ours = [(name, getattr(Heartbeat, name).offset, getattr(Heartbeat, name).size)
            for name, _ in Heartbeat._fields_[:len(fields)]]
    theirs = [(f.name, f.offset, f.size) for f in fields]
    if not fields or ours != theirs:
        return f"struct heartbeat: {theirs} in C, Heartbeat's first fields are {ours}"
    return None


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
        fields.append(FieldLayout(row.structure.decode(), row.name.decode(), row.kind.decode(), row.c_type.decode(),
                                  row.offset, row.size))
    constants, rows = {}, constants_of()
    for k in range(10_000):
        if rows[k].name is None:
            break
        constants[rows[k].name.decode()] = rows[k].value
    return fields, {c: size_of(c.encode()) for c in (*STRUCTURES, "heartbeat")}, constants


@lru_cache(maxsize=1)
def _loaded():
    """(the loop's function, its layout, None), or (None, None, why not)."""
    path = library_path()
    if path is None:
        return None, None, f"not built ({Path(__file__).with_name(_NAME)}.*.so is missing: pip install compiles it)"
    try:
        library = ctypes.CDLL(str(path))
        source, function = library.cosim_step_block_source, library.cosim_step_block
    except (OSError, AttributeError) as exc:
        return None, None, f"{path.name} does not load: {exc}"
    source.argtypes, source.restype = [], ctypes.c_char_p
    built_from = source().decode("ascii", "replace")
    if SOURCE.exists() and built_from != hashlib.sha256(SOURCE.read_bytes()).hexdigest():
        return None, None, f"{path.name} was built from another step_block.c (pip install -e . builds it again)"
    try:
        tables = read_fields(library)
    except AttributeError as exc:
        return None, None, f"{path.name} does not export its structures: {exc}"
    shared = build_layout(*tables)
    if isinstance(shared, str):
        return None, None, f"{path.name}'s structures are not those ctypes lays out: {shared}"
    function.argtypes = [ctypes.POINTER(shared.Plan), c_int64, ctypes.POINTER(shared.Outcome)]
    function.restype = None
    return function, shared, None
