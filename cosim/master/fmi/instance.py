"""One FMU instance, driven through fmpy, with value references resolved once.

``FmuInstance`` owns one ``fmpy.fmi2.FMU2Slave`` and hands out ``RealPort``
objects (``port.py``) that read or write a fixed set of Real variables with
preallocated ctypes buffers, so the per-step cost is one FMI call per port.
The FMU's files come from an ``FmuArchive`` (``archive.py``).
"""
from __future__ import annotations

import ctypes
import itertools
import logging
import os
import weakref
from typing import Sequence

from cosim.errors import FmuError
from cosim.master.fmi import pythonfmu_exit
from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.port import RealPort

log = logging.getLogger(__name__)

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


_LOG_TARGETS: "weakref.WeakValueDictionary[int, FmuInstance]" = weakref.WeakValueDictionary()
_LOG_KEYS = itertools.count(1)
_LOGGER = None


def _dispatching_logger():
    """The one logger callback of the process, alive for its lifetime.

    It routes each message to its instance by the componentEnvironment key, so
    no instance's messages go to another and no freed callback is ever called.
    """
    global _LOGGER
    if _LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(environment, instance_name, status, category, message):
            target = _LOG_TARGETS.get(environment or 0)
            if target is not None:
                target._log(status, category, message)
            else:
                log.warning("[%s] %s: %s", status, (instance_name or b"?").decode("utf-8", "replace"),
                            (message or b"").decode("utf-8", "replace"))

        _LOGGER = fmi2CallbackLoggerTYPE(dispatch)
    return _LOGGER


class FmuInstance:
    """One instance of an FMU in an execution."""

    def __init__(self, name: str, archive: FmuArchive) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._log_key = next(_LOG_KEYS)
        _LOG_TARGETS[self._log_key] = self
        self.name = name
        self.archive = archive
        self.messages: list[tuple[str, str, str]] = []
        md = archive.model_description
        cwd = os.getcwd()
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(archive.unzip_dir),
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        except Exception as exc:  # fmpy wraps dlopen's OSError and a missing symbol's AttributeError
            reason = str(exc.__context__ or exc).replace(str(archive.unzip_dir / archive.binary), "").lstrip(": ")
            raise FmuError(f"{archive.path}: cannot load its binary {archive.binary}: {reason}") from None
        finally:
            os.chdir(cwd)                        # fmpy changes into the binary's folder and stays there on failure
        self._instantiated = False
        self.fatal = False

    # -- lifecycle -------------------------------------------------------------------------
    def instantiate(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _dispatching_logger()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = self._log_key
        # fmpy's printf proxy keeps ONE Python logger per process; re-register ours, because any
        # other fmpy user (simulate_fmu, say) may have left a temporary one that is freed by now.
        addLoggerProxy(ctypes.byref(callbacks))
        pythonfmu_exit.remember(self.slave.dll._name)
        try:
            self.slave.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception as exc:
            raise FmuError(f"instance {self.name!r}: fmi2Instantiate failed: {exc}{self._recent_messages()}") from None
        self._instantiated = True

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.messages.append((label, (category or b"").decode("utf-8", "replace"), text))
        log.log(logging.WARNING if status >= 1 else logging.DEBUG, "[%s] %s: %s", label, self.name, text)

    def _recent_messages(self, count: int = 3) -> str:
        relevant = [m for m in self.messages if m[0] != "ok"][-count:]
        return "".join(f"\n  [{label}] {text}" for label, _, text in relevant)

    def call(self, function: str, *args) -> None:
        """Call an FMI function of this instance; a failing status becomes an FmuError."""
        self._checked(getattr(self.slave, function), self.slave.component, *args)

    def setup(self, start_time: float, stop_time: float | None) -> None:
        self._checked(self.slave.setupExperiment, startTime=start_time, stopTime=stop_time)

    def enter_initialization_mode(self) -> None:
        self._checked(self.slave.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        self._checked(self.slave.exitInitializationMode)
        errors = [text for label, _, text in self.messages if label in ("error", "fatal")]
        if errors:
            raise FmuError(f"instance {self.name!r} reported errors during initialization:\n  "
                           + "\n  ".join(errors))

    def do_step(self, time: float, step: float) -> None:
        self.call("fmi2DoStep", time, step, 1)

    def get_state(self):
        return self._checked(self.slave.getFMUstate)

    def set_state(self, state) -> None:
        self._checked(self.slave.setFMUstate, state)

    def free_state(self, state) -> None:
        self._checked(self.slave.freeFMUstate, state)

    def close(self) -> None:
        """Terminate and free; safe to call after a failure.

        After fmi2Fatal no FMI function may be called (pythonfmu frees its Python
        object on a fatal error, so freeing the instance again corrupts memory):
        such an instance is left allocated.
        """
        if not self._instantiated:
            return
        self._instantiated = False
        if self.fatal:
            log.warning("instance %s returned fmi2Fatal; it is not terminated or freed", self.name)
            return
        try:
            self.slave.terminate()
        except Exception as exc:  # a failed instance may refuse to terminate
            log.debug("instance %s: terminate failed: %s", self.name, exc)
        try:
            self.slave.freeInstance()
        except Exception as exc:
            log.debug("instance %s: freeInstance failed: %s", self.name, exc)

    def _checked(self, method, *args, **kwargs):
        from fmpy.fmi1 import FMICallException

        try:
            return method(*args, **kwargs)
        except FMICallException as exc:
            self.fatal = self.fatal or exc.status >= 4
            raise FmuError(f"instance {self.name!r}: {exc}{self._recent_messages()}") from None
        except Exception as exc:
            raise FmuError(f"instance {self.name!r}: {exc}{self._recent_messages()}") from None

    # -- variables -------------------------------------------------------------------------
    @property
    def model_description(self):
        return self.archive.model_description

    def variable(self, name: str):
        return self.archive.variable(name, self.name)

    def real_reference(self, name: str) -> int:
        variable = self.variable(name)
        if variable.type != "Real":
            raise FmuError(f"instance {self.name!r}: variable {name!r} is {variable.type}, expected Real")
        return variable.valueReference

    def port(self, names: Sequence[str]) -> RealPort:
        return RealPort(self, names)

    def set_values(self, values: dict[str, float | int]) -> None:
        """Set parameters or start values by name, each checked against the model description."""
        for name, value in values.items():
            variable = self.variable(name)
            vr = [variable.valueReference]
            if variable.type == "Real":
                self._checked(self.slave.setReal, vr, [float(value)])
            elif variable.type in ("Integer", "Enumeration"):
                self._checked(self.slave.setInteger, vr, [int(value)])
            elif variable.type == "Boolean":
                self._checked(self.slave.setBoolean, vr, [bool(value)])
            else:
                self._checked(self.slave.setString, vr, [str(value)])

    def get_value(self, name: str) -> float:
        variable = self.variable(name)
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                  "Boolean": self.slave.getBoolean}.get(variable.type)
        if getter is None:
            raise FmuError(f"instance {self.name!r}: cannot read {variable.type} variable {name!r} as a number")
        return float(self._checked(getter, [variable.valueReference])[0])
