"""What a C or C++ host needs to run this project's FMUs with the Python that runs this module.

The FMUs' binary (the guard layer, ``fmus/fmi2_guard.c``) calls into CPython but has no ``DT_NEEDED`` on
libpython, and the slaves import numpy.  Loaded by a program that is not Python, the guard loads libpython by
its soname where the host has not loaded one, which finds the system's if there is one (another Python than
the venv's), and fmi2Instantiate fails with ``No module named 'numpy'`` unless numpy is on ``PYTHONPATH``.
``LD_PRELOAD`` makes it this Python's libpython.

``PYTHONHOME`` is given too: CPython looks for its standard library from the program it runs in upward before
it falls back to the prefix it was built with.  A host started under ``/usr`` with a pyenv libpython gets the
system's ``/usr/lib/python3.11`` (seen on this machine); ``PYTHONHOME`` makes the choice independent of where
the host is.
"""
from __future__ import annotations

import importlib.util
import json
import shlex
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import CosimError


@dataclass(frozen=True)
class HostEnvironment:
    python: str                  #: the version, e.g. 3.11.7
    executable: str
    libpython: Path              #: the shared library to load before any FMU
    pythonhome: str
    pythonpath: str              #: the folder numpy is imported from

    def variables(self) -> dict[str, str]:
        """The environment variables, in the order they are printed."""
        return {"LD_PRELOAD": str(self.libpython), "PYTHONHOME": self.pythonhome, "PYTHONPATH": self.pythonpath}


def _libpython() -> Path:
    """The shared libpython of this interpreter, by sysconfig's names (the soname first), checked to exist."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    names = [sysconfig.get_config_var(key) for key in ("INSTSONAME", "LDLIBRARY")]
    tried = [Path(libdir, name) for name in names if name and ".so" in name]
    for path in tried:
        if path.is_file():
            return path
    raise CosimError(f"this Python ({sys.executable}) has no shared libpython "
                     f"(looked for {', '.join(map(str, tried)) or 'LIBDIR/INSTSONAME: not set'}): a C host cannot "
                     f"load the FMUs with it; use a Python built with --enable-shared")


def _pythonhome() -> str:
    """The installation the standard library comes from, as PYTHONHOME (``prefix:exec_prefix`` if they differ)."""
    stdlib = Path(sys.base_prefix, sys.platlibdir, f"python{sys.version_info.major}.{sys.version_info.minor}")
    if not (stdlib / "os.py").is_file():
        raise CosimError(f"this Python ({sys.executable}): no standard library at {stdlib}, where PYTHONHOME="
                         f"{sys.base_prefix} would send an embedded interpreter")
    home = sys.base_prefix
    return home if sys.base_exec_prefix == home else f"{home}:{sys.base_exec_prefix}"


def _numpy_folder() -> str:
    spec = importlib.util.find_spec("numpy")
    if spec is None or spec.origin is None:
        raise CosimError(f"numpy is not installed in this Python ({sys.executable}); the FMUs import it")
    return str(Path(spec.origin).resolve().parents[1])


def host_environment() -> HostEnvironment:
    version = ".".join(map(str, sys.version_info[:3]))
    return HostEnvironment(version, sys.executable, _libpython(), _pythonhome(), _numpy_folder())


def as_shell(env: HostEnvironment) -> str:
    """``export`` lines for a POSIX shell, with a comment saying for which Python and for whom."""
    lines = [f"# a C or C++ host of the project's FMUs, with Python {env.python} ({env.executable});",
             "# for the host's process only: LD_PRELOAD loads this libpython into every program started with it"]
    lines += [f"export {name}={shlex.quote(value)}" for name, value in env.variables().items()]
    return "\n".join(lines)


def as_json(env: HostEnvironment) -> str:
    return json.dumps({"python": env.python, "executable": env.executable, "libpython": str(env.libpython),
                       "environment": env.variables()}, indent=2)
