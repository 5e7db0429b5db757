"""One FMU instance, driven through fmpy, with value references resolved once.

``FmuInstance`` owns one ``fmpy.fmi2.FMU2Slave`` and hands out ports
(``port.py``) that read or write a fixed set of variables with preallocated
ctypes buffers, so the per-step cost is one FMI call per port (and type).
The FMU's files come from an ``FmuArchive`` (``archive.py``).  Every FMI call
is announced in a ``Heartbeat`` and timed into the instance's
``CallStatistics`` (``heartbeat.py``).
"""
from __future__ import annotations

import collections
import ctypes
import itertools
import logging
import os
import time
import weakref
from typing import Callable, NoReturn, Sequence

from cosim.errors import FmuError
from cosim.master.fmi import pythonfmu_exit
from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.fmu_log import FmuLog
from cosim.master.fmi.heartbeat import FUNCTIONS, CallStatistics, Heartbeat
from cosim.master.fmi.port import RealPort, TypedPort, make_port
from cosim.master.instances import InstanceTerminated
from cosim.master.texts import TextTable

log = logging.getLogger(__name__)

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_WARNING, _DISCARD, _ERROR, _FATAL = 1, 2, 3, 4
#: how many of an instance's newest messages it keeps in memory (an FMU that logs every step stays bounded)
KEPT_MESSAGES = 200
#: the variable types a port reads and writes (as float64 values; a String as its text's code)
PORT_TYPES = ("Real", "Integer", "Boolean", "String")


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


#: pythonfmu 0.7.0 opens the fmi2Fatal message of an escaped Python exception with this line
_PYTHONFMU_FATAL = "Fatal py exception encountered: "


def _without_pythonfmu_header(text: str) -> str:
    """pythonfmu's fatal message without its first line, which names its own C++ call, not the cause."""
    head, _, rest = text.partition("\n")
    return rest.strip() if head.startswith(_PYTHONFMU_FATAL) and rest.strip() else text


def _condensed(text: str) -> str:
    """A message of more than two lines as its first and last line (fmu.log keeps it whole)."""
    lines = [line for line in text.strip().split("\n") if line.strip()]
    return text.strip() if len(lines) <= 2 else f"{lines[0]} ... {lines[-1].strip()}"


class FmuInstance:
    """One instance of an FMU in an execution."""

    def __init__(self, name: str, archive: FmuArchive, heartbeat: Heartbeat | None = None,
                 fmu_log: FmuLog | None = None) -> None:
        """``heartbeat``: where the calls are announced (a private one if none is given);
        ``fmu_log``: where the instance's messages (and, if it says so, its calls) are saved."""
        from fmpy.fmi2 import FMU2Slave

        self._log_key = next(_LOG_KEYS)
        _LOG_TARGETS[self._log_key] = self
        self.name = name
        self.archive = archive
        #: the newest messages (status, category, text), for error messages; fmu.log keeps them all
        self.messages: collections.deque[tuple[str, str, str]] = collections.deque(maxlen=KEPT_MESSAGES)
        #: error and fatal messages logged so far (a C integer: the compiled step loop reads it too)
        self._errors_logged = ctypes.c_int64(0)
        self.statistics = CallStatistics()
        self._heartbeat = heartbeat if heartbeat is not None else Heartbeat()
        number = self._heartbeat.register(name)
        self._codes = {function: self._heartbeat.code(number, function) for function in FUNCTIONS}
        self._heartbeat.call = self._codes["loading"]
        md = archive.model_description
        self._fmu_log = fmu_log
        call_logger = (lambda text: fmu_log.call(name, text)) if fmu_log is not None and fmu_log.calls else None
        cwd = os.getcwd()
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(archive.unzip_dir),
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name,
                                   fmiCallLogger=call_logger)
        except Exception as exc:  # fmpy wraps dlopen's OSError and a missing symbol's AttributeError
            reason = str(exc.__context__ or exc).replace(str(archive.unzip_dir / archive.binary), "").lstrip(": ")
            raise FmuError(f"{archive.path}: cannot load its binary {archive.binary}: {reason}") from None
        finally:
            os.chdir(cwd)                        # fmpy changes into the binary's folder and stays there on failure
        self._functions = None if call_logger else self.slave._functions
        self._callers: dict[str, Callable[..., None]] = {}
        self._step = self.caller("fmi2DoStep")
        self._instantiated = False
        self._status = 0                         # the newest failing call's status
        self.fatal = False
        #: a call returned fmi2Error: FMI 2.0 then allows fmi2FreeInstance and fmi2Reset only, not fmi2Terminate
        self.errored = False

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
        self._heartbeat.call = self._codes["fmi2Instantiate"]
        try:
            self.slave.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception as exc:
            raise FmuError(f"instance {self.name!r}: fmi2Instantiate failed: {exc}{self._recent_messages()}") from None
        self._instantiated = True

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        category_text = (category or b"").decode("utf-8", "replace")
        self.messages.append((label, category_text, text))
        if label in ("error", "fatal"):
            self._errors_logged.value += 1
        if self._fmu_log is not None:
            self._fmu_log.message(self.name, label, category_text, text)
        log.log(logging.WARNING if status >= 1 else logging.DEBUG, "[%s] %s: %s", label, self.name, text)

    def _recent_messages(self, count: int = 3) -> str:
        """The newest warnings and errors, for an error message; a long one (a traceback) by its ends."""
        relevant = [m for m in self.messages if m[0] != "ok"][-count:]
        return "".join(f"\n  [{label}] {_condensed(text)}" for label, _, text in relevant)

    def caller(self, function: str) -> Callable[..., None]:
        """A call of this instance's FMI ``function`` (its three arguments after the instance), a failing status
        an FmuError, with every look-up done once (made on first use, then kept).

        The hot path (ports, fmi2DoStep): the C function itself, whose argument types fmpy has set, without
        fmpy's Python wrapper around it, each call counted (``CallStatistics.add``, as every other call of the
        instance is, and as the compiled loop counts its own); with ``--fmi-log`` the wrapper stays, as it writes
        each call."""
        made = self._callers.get(function)
        if made is None:
            made = self._callers[function] = self._make_caller(function)
        return made

    def _make_caller(self, function: str) -> Callable[..., None]:
        slave = self.slave
        if self._functions is None:
            method = getattr(slave, function)
            return lambda *args: self._checked(function, method, slave.component, *args)
        c_function, heartbeat, code = self._functions[function], self._heartbeat, self._codes[function]
        count, clock = self.statistics.add, time.perf_counter

        def call(first, second, third) -> None:       # every function a port or step calls takes three
            heartbeat.call = code
            started = clock()
            status = c_function(slave.component, first, second, third)
            count(function, clock() - started, heartbeat.time)
            if status > _WARNING:
                self._failed(function, status)

        return call

    def _failed(self, function: str, status: int) -> NoReturn:
        self._status = status
        self.fatal = self.fatal or status >= _FATAL
        self.errored = self.errored or status == _ERROR
        label = _STATUS[status] if 0 <= status < len(_STATUS) else "illegal return code"
        raise FmuError(f"instance {self.name!r}: {function} failed with status {status} ({label})."
                       f"{self._recent_messages()}")

    def setup(self, start_time: float, stop_time: float | None) -> None:
        """fmi2SetupExperiment, with the default experiment's tolerance where it gives one (as FMPy gives it: an
        FMU's own solver may use it)."""
        experiment = self.model_description.defaultExperiment
        tolerance = experiment.tolerance if experiment is not None else None
        self._checked("fmi2SetupExperiment", self.slave.setupExperiment,
                      tolerance=None if tolerance is None else float(tolerance), startTime=start_time,
                      stopTime=stop_time)

    def enter_initialization_mode(self) -> None:
        self._checked("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        """Leave initialization; an error or fatal message logged so far fails it with those messages.

        Our slaves refuse a bad parameter here with fmi2Fatal (pythonfmu's only way to fail it),
        the reason in the message; another FMU may log an error and return OK.
        """
        try:
            self._checked("fmi2ExitInitializationMode", self.slave.exitInitializationMode)
        except FmuError as exc:
            failure: FmuError | None = exc
        else:
            failure = None
        errors = [_without_pythonfmu_header(text) for label, _, text in self.messages if label in ("error", "fatal")]
        if errors:
            raise FmuError(f"instance {self.name!r} reported errors during initialization:\n  "
                           + "\n  ".join(errors)) from None
        if failure is not None:
            raise failure

    def do_step(self, time: float, step: float) -> None:
        self._heartbeat.time = time
        logged = self._errors_logged.value
        try:
            self._step(time, step, 1)
        except FmuError:
            self._end_if_terminated(time, logged)
            raise

    def _end_if_terminated(self, time: float, logged: int) -> None:
        """After a failed fmi2DoStep: a discard with no error logged since ``logged`` by an FMU that says it
        terminated ends the run (``InstanceTerminated``); otherwise the failure stands."""
        if self._status == _DISCARD and self._errors_logged.value == logged and self._terminated():
            raise InstanceTerminated(self.name, time) from None

    def call_failed(self, function: str, status: int, time: float | None = None, logged: int = 0) -> NoReturn:
        """Raise for a failing ``function`` as the instance's own calls do: an FmuError, or for the fmi2DoStep of
        a step at ``time`` ``InstanceTerminated`` where the FMU ended the run (``logged``: the errors logged
        before the step)."""
        try:
            self._failed(function, status)
        except FmuError:
            if function == "fmi2DoStep":
                self._end_if_terminated(time, logged)
            raise

    def native_calls(self) -> tuple[int, int, int, int, tuple[int, int, int], ctypes.c_int64, Heartbeat] | None:
        """For the compiled step loop: the component and the addresses of fmi2SetReal, fmi2DoStep and
        fmi2GetReal, their heartbeat codes, the errors-logged counter and the heartbeat; None with
        ``--fmi-log`` (fmpy's wrapper writes each call).  After ``instantiate``."""
        if self._functions is None:
            return None
        functions = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
        address = [ctypes.cast(self._functions[f], ctypes.c_void_p).value for f in functions]
        codes = tuple(self._codes[f] for f in functions)
        return self.slave.component, *address, codes, self._errors_logged, self._heartbeat

    def _terminated(self) -> bool:
        """fmi2GetBooleanStatus(fmi2Terminated); an FMU that cannot say has not ended the run."""
        from fmpy.fmi2 import fmi2Terminated

        try:
            return bool(self._checked("fmi2GetBooleanStatus", self.slave.getBooleanStatus, fmi2Terminated))
        except FmuError:
            return False

    def last_successful_time(self) -> float | None:
        """fmi2GetRealStatus(fmi2LastSuccessfulTime): where an FMU that ended the run inside a step got to (FMPy
        samples its outputs there); None if it cannot say."""
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        try:
            return float(self._checked("fmi2GetRealStatus", self.slave.getRealStatus, fmi2LastSuccessfulTime))
        except FmuError:
            return None

    def get_state(self):
        return self._checked("fmi2GetFMUstate", self.slave.getFMUstate)

    def set_state(self, state) -> None:
        self._checked("fmi2SetFMUstate", self.slave.setFMUstate, state)

    def free_state(self, state) -> None:
        self._checked("fmi2FreeFMUstate", self.slave.freeFMUstate, state)

    def close(self) -> None:
        """Terminate and free; safe to call after a failure (after fmi2Error only freed, as FMI 2.0 allows).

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
            if not self.errored:
                self._heartbeat.call = self._codes["fmi2Terminate"]
                self.slave.terminate()
        except Exception as exc:  # a failed instance may refuse to terminate
            log.debug("instance %s: terminate failed: %s", self.name, exc)
        try:
            self._heartbeat.call = self._codes["fmi2FreeInstance"]
            self.slave.freeInstance()
        except Exception as exc:
            log.debug("instance %s: freeInstance failed: %s", self.name, exc)

    def _checked(self, function: str, method, *args, **kwargs):
        """Announce, time and call ``function`` (through fmpy's ``method``); a failing status is an FmuError."""
        from fmpy.fmi1 import FMICallException

        heartbeat = self._heartbeat
        heartbeat.call = self._codes[function]
        started = time.perf_counter()
        try:
            return method(*args, **kwargs)
        except FMICallException as exc:
            self._status = exc.status
            self.fatal = self.fatal or exc.status >= _FATAL
            self.errored = self.errored or exc.status == _ERROR
            raise FmuError(f"instance {self.name!r}: {exc}{self._recent_messages()}") from None
        except Exception as exc:
            raise FmuError(f"instance {self.name!r}: {exc}{self._recent_messages()}") from None
        finally:
            self.statistics.add(function, time.perf_counter() - started, heartbeat.time)

    # -- variables -------------------------------------------------------------------------
    @property
    def model_description(self):
        return self.archive.model_description

    def variable(self, name: str):
        return self.archive.variable(name, self.name)

    def reference(self, name: str) -> tuple[str, int]:
        """The variable's type for a port (Enumeration as Integer) and its value reference."""
        variable = self.variable(name)
        kind = "Integer" if variable.type == "Enumeration" else variable.type
        if kind not in PORT_TYPES:
            raise FmuError(f"instance {self.name!r}: variable {name!r} is {variable.type}: only Real, Integer, "
                           f"Boolean and String variables can be connected or recorded")
        return kind, variable.valueReference

    def port(self, names: Sequence[str], texts: TextTable | None = None) -> RealPort | TypedPort:
        return make_port(self, names, texts)

    def set_values(self, values: dict[str, float | int]) -> None:
        """Set parameters or start values by name, each checked against the model description."""
        for name, value in values.items():
            variable = self.variable(name)
            vr = [variable.valueReference]
            if variable.type == "Real":
                self._checked("fmi2SetReal", self.slave.setReal, vr, [float(value)])
            elif variable.type in ("Integer", "Enumeration"):
                self._checked("fmi2SetInteger", self.slave.setInteger, vr, [int(value)])
            elif variable.type == "Boolean":
                self._checked("fmi2SetBoolean", self.slave.setBoolean, vr, [bool(value)])
            else:
                self._checked("fmi2SetString", self.slave.setString, vr, [str(value)])

    def get_value(self, name: str) -> float | str:
        """A number as a float; a String's text."""
        variable = self.variable(name)
        kind = "Integer" if variable.type == "Enumeration" else variable.type
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                  "Boolean": self.slave.getBoolean, "String": self.slave.getString}.get(kind)
        if getter is None:
            raise FmuError(f"instance {self.name!r}: cannot read {variable.type} variable {name!r}")
        value = self._checked(f"fmi2Get{kind}", getter, [variable.valueReference])[0]
        return (value or b"").decode("utf-8", "replace") if kind == "String" else float(value)
