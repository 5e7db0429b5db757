"""The one compiled part of the package: the master's step loop in C (``cosim/master/kernel``).

It is a plain C library that ``kernel.py`` loads with ctypes (it uses no Python API), built as an
extension so that ``pip install`` compiles it where the package is installed.  Optional: without a C
compiler the install goes on, and the master steps in Python (the same numbers, slower).
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension("cosim.master.kernel._step_block", ["cosim/master/kernel/step_block.c"],
                             extra_compile_args=["-O2", "-ffp-contract=off", "-Wall", "-Wextra"],
                             optional=True)])
