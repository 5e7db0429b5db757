"""The one compiled part of the package: the master's step loop in C (``cosim/master/kernel``).

It is a plain C library that ``kernel/library.py`` loads with ctypes (it uses no Python API), built as an
extension so that ``pip install`` compiles it where the package is installed.  Optional: without a C
compiler the install goes on, and the master steps in Python (the same numbers, slower).  The library
carries the SHA-256 of its source, so a library built from another ``step_block.c`` is not used.
"""
import hashlib
from pathlib import Path

from setuptools import Extension, setup

SOURCE = "cosim/master/kernel/step_block.c"
DIGEST = hashlib.sha256((Path(__file__).parent / SOURCE).read_bytes()).hexdigest()

setup(ext_modules=[Extension("cosim.master.kernel._step_block", [SOURCE], libraries=["m"],
                             define_macros=[("STEP_BLOCK_SOURCE", f'"{DIGEST}"')],
                             extra_compile_args=["-O2", "-ffp-contract=off", "-Wall", "-Wextra"],
                             optional=True)])
