"""The compiled step loop (``step_block.c``), loaded with ctypes, and its structures as ctypes declares them.

``pip install`` builds the library beside this file (``setup.py``; optional, so an install without a C
compiler goes on without it).  ``COSIM_COMPILED_STEPS=0`` in the environment leaves it unused: the master
then steps in Python, with the same numbers.  A library is used only if it was built from the
``step_block.c`` beside it (the SHA-256 it carries) and its structures have the sizes declared here.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import os
from functools import lru_cache
from pathlib import Path

#: the environment variable that turns the compiled loop off (``0``)
SWITCH = "COSIM_COMPILED_STEPS"
_NAME = "_step_block"
#: the source the library must have been built from
SOURCE = Path(__file__).with_name("step_block.c")

c_int64, c_double, c_void_p = ctypes.c_int64, ctypes.c_double, ctypes.c_void_p
_int64s, _doubles = ctypes.POINTER(c_int64), ctypes.POINTER(c_double)
_references = ctypes.POINTER(ctypes.c_uint)

#: the outcome kinds (``enum`` in ``step_block.c``)
DONE, STOPPED, FAILED, ROW_FAILED, DIVERGED = range(5)
#: the FMI functions a block calls, by the code ``struct statistics`` and ``struct outcome`` give them
FUNCTIONS = {1: "fmi2SetReal", 2: "fmi2DoStep", 3: "fmi2GetReal"}


class Statistics(ctypes.Structure):
    _fields_ = [("calls", c_int64), ("total", c_double), ("slowest", c_double), ("slowest_function", c_int64),
                ("slowest_time", c_double)]


class Instance(ctypes.Structure):
    _fields_ = [("heartbeat", c_void_p), ("component", c_void_p), ("set_real", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p),
                ("code_set", c_int64), ("code_step", c_int64), ("code_get", c_int64),
                ("errors_logged", _int64s), ("statistics", ctypes.POINTER(Statistics)),
                ("n_in", c_int64), ("in_references", _references), ("in_values", _doubles),
                ("n_out", c_int64), ("out_references", _references), ("out_values", _doubles),
                ("out_start", _doubles), ("ring", _doubles), ("samples", c_int64),
                ("n_held", c_int64), ("held", _int64s), ("n_offsets", c_int64), ("offsets", _int64s),
                ("n_sources", c_int64), ("sources", _int64s),
                ("n_pins", c_int64), ("pin_positions", _int64s), ("pin_values", _doubles)]


class Recorded(ctypes.Structure):
    _fields_ = [("instance", c_int64), ("reference", ctypes.c_uint)]


class Plan(ctypes.Structure):
    _fields_ = [("stop", _int64s), ("jacobi", c_int64), ("depth", c_int64),
                ("n_instances", c_int64), ("instances", ctypes.POINTER(Instance)), ("order", _int64s),
                ("n_sources", c_int64), ("n_perturbations", c_int64), ("n_recorded", c_int64),
                ("recorded", ctypes.POINTER(Recorded)), ("bound", c_double),
                ("at", _doubles), ("length", _doubles), ("end", _doubles),
                ("source_rows", _doubles), ("perturbation_rows", _doubles),
                ("cells", _doubles), ("width", c_int64), ("count", _int64s), ("count_base", c_int64),
                ("row", _doubles), ("thinned", c_int64), ("interval", c_double), ("interval_start", c_double),
                ("slack", c_double), ("threshold", c_double)]


class Outcome(ctypes.Structure):
    _fields_ = [("kind", c_int64), ("steps", c_int64), ("rows", c_int64), ("instance", c_int64),
                ("function", c_int64), ("status", c_int64), ("errors_before", c_int64), ("column", c_int64), ("value", c_double), ("time", c_double)]


def library_path() -> Path | None:
    """The built library beside this file, if ``pip install`` built it."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = Path(__file__).with_name(_NAME + suffix)
        if path.exists():
            return path
    return None


#: the structures in the order ``cosim_step_block_layout`` gives their sizes
_LAYOUT = (Plan, Instance, Outcome, Statistics, Recorded)


def step_block():
    """``cosim_step_block(plan, steps, outcome)``, or None: not built, or turned off (``unavailable``)."""
    return None if unavailable() is not None else _loaded()[0]


def unavailable() -> str | None:
    """Why the compiled loop cannot be used in this process, or None."""
    if os.environ.get(SWITCH, "1") == "0":
        return f"{SWITCH}=0"
    return _loaded()[1]


@lru_cache(maxsize=1)
def _loaded():
    """(the loop's function, None), or (None, why not)."""
    path = library_path()
    if path is None:
        return None, f"not built ({Path(__file__).with_name(_NAME)}.*.so is missing: pip install compiles it)"
    try:
        library = ctypes.CDLL(str(path))
        source, layout, function = library.cosim_step_block_source, library.cosim_step_block_layout, \
            library.cosim_step_block
    except (OSError, AttributeError) as exc:
        return None, f"{path.name} does not load: {exc}"
    source.argtypes, source.restype = [], ctypes.c_char_p
    layout.argtypes, layout.restype = [c_int64], c_int64
    built_from = source().decode("ascii", "replace")
    if SOURCE.exists() and built_from != hashlib.sha256(SOURCE.read_bytes()).hexdigest():
        return None, f"{path.name} was built from another step_block.c (pip install -e . builds it again)"
    if [layout(k) for k in range(len(_LAYOUT))] != [ctypes.sizeof(s) for s in _LAYOUT]:
        return None, f"{path.name}'s structures are not those that library.py declares"
    function.argtypes = [ctypes.POINTER(Plan), c_int64, ctypes.POINTER(Outcome)]
    function.restype = None
    return function, None
