"""What every slave of this project needs to dodge pythonfmu 0.7.0's traps, and the base class that applies it.

``cosim build-fmus`` bundles this file into each FMU as ``<slave>_lib.support``,
so two FMUs never share a module name (pythonfmu issue #228: all Python FMUs
in one process share one interpreter and ``sys.modules``).

``SlaveBase`` holds all of the below, so a slave declares only its variables
and its physics.  pythonfmu 0.7.0 (since PR #217, first in 0.6.4) takes as the
model the class of the slave module whose MRO reaches ``Fmi2Slave`` deepest,
at build time (``builder.get_model_class``) and when the FMU loads; abstract
classes are skipped.  The slaves reach the base as ``support.SlaveBase`` (not a
member of their module), and it is abstract besides, so the slave's own class
is the model (``tests/test_slave_base.py`` checks pythonfmu's choice).

* ``guarded_step``: an exception escaping ``do_step`` becomes fmi2Fatal and
  leaves a dangling instance; here it is logged with its traceback and the
  step returns ``False`` (fmi2Discard).
* ``check_setup``: pythonfmu ignores what ``exit_initialization_mode``
  returns; a bad parameter is raised as ``InvalidParameter`` (fmi2Fatal,
  the reason in the log) so that every host sees the failure.
* ``log``: pythonfmu hands the message to C as a printf format; ``%`` is
  escaped so that the text arrives as written.
* ``capture_state``/``restore_state``/``state_to_bytes``/``state_from_bytes``:
  the default FMU state holds only registered variables and keeps references
  to mutable objects; these copy the full state (lists and dicts included) and
  serialize it.
* ``complete_model_structure``: pythonfmu writes no ``<InitialUnknowns>`` and
  no output dependencies.
* ``add_units``: pythonfmu's ``Real`` takes no unit; the slave's table of
  units is written into the modelDescription with its ``<UnitDefinitions>``.
* ``get_real``/``set_real`` (and the Integer and Boolean ones): pythonfmu calls
  one Python getter or setter per variable, checking its type each time.  A
  variable registered with ``register_stored`` lives in ``self.values[name]``
  and is read or written there directly; each list of value references a host
  passes is checked once, as pythonfmu checks it, and its plan kept.
"""
from __future__ import annotations

import json
import traceback
from abc import abstractmethod
from typing import Any, Callable, Iterable, Mapping, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, ScalarVariable

from .models import units as unit_table


def escape_printf(message: str) -> str:
    return message.replace("%", "%%")


def log(slave: Any, message: str, status: Fmi2Status = Fmi2Status.ok) -> None:
    slave.log(escape_printf(message), status)


class InvalidParameter(ValueError):
    """A parameter refused at fmi2ExitInitializationMode.

    pythonfmu writes ``repr`` of the exception into its fmi2Fatal message, so
    the repr is the message itself: every host's log shows the reason as written.
    """

    def __repr__(self) -> str:
        return str(self)


def check_setup(slave: Any, setup: Callable[[], Any]) -> None:
    """Run the set-up of exit_initialization_mode; a ValueError fails it as InvalidParameter.

    pythonfmu 0.7.0 ignores what exit_initialization_mode returns: only an
    exception fails fmi2ExitInitializationMode, as fmi2Fatal, with the
    exception's repr in the FMU's log.  Returning instead would let a host
    that does not read the log run the bad parameter (FMPy, fmusim: exit 0).
    """
    try:
        setup()
    except ValueError as exc:
        raise InvalidParameter(f"{slave.instance_name}: invalid parameter: {exc}") from None


def guarded_step(slave: Any, advance: Callable[[float, float], None],
                 current_time: float, step_size: float) -> bool:
    """Run ``advance``; on any exception log the traceback and return False."""
    try:
        advance(current_time, step_size)
    except Exception:  # noqa: BLE001 - nothing may escape into the C layer
        log(slave, f"{slave.instance_name}: do_step(t={current_time!r}, h={step_size!r}) "
                   f"failed:\n{traceback.format_exc()}", Fmi2Status.error)
        return False
    return True


def _plain(value: Any) -> Any:
    """A deep, JSON-able copy (a tuple becomes a list)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def capture_state(attributes: Mapping[str, Any]) -> dict[str, Any]:
    """Copy the named attributes so that later steps cannot change the copy."""
    return {name: _plain(value) for name, value in attributes.items()}


def restore_state(slave: Any, state: Mapping[str, Any]) -> None:
    """Set attributes from a captured state, copying again so the state stays reusable."""
    for name, value in state.items():
        if isinstance(value, (dict, list)):
            setattr(slave, name, type(value)(value))
        else:
            setattr(slave, name, value)


def state_to_bytes(state: Mapping[str, Any]) -> bytes:
    # repr-based float formatting in json round-trips every double exactly.
    return json.dumps(state, allow_nan=True).encode("utf-8")


def state_from_bytes(data: bytes) -> dict[str, Any]:
    # fmpy's deSerializeFMUstate passes one trailing NUL (a C string buffer).
    return json.loads(data.rstrip(b"\0").decode("utf-8"))


def complete_model_structure(root: Element, output_dependencies: Mapping[str, Iterable[str]],
                             initial_dependencies: Mapping[str, Iterable[str]] = {}) -> Element:
    """Add output dependencies and the ``<InitialUnknowns>`` pythonfmu leaves out.

    ``output_dependencies`` names, for each output, the inputs it depends on
    directly (an empty list: it depends on the state only); ``initial_dependencies``, for each initial unknown,
    the knowns of initialization (inputs, parameters, start values) its value after initialization depends on.
    An initial unknown without them gets no ``dependencies``, which FMI 2.0 reads as "on every known".
    """
    variables = root.find("ModelVariables")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(variables)}
    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    if outputs is not None:
        for unknown in outputs:
            name = variables[int(unknown.get("index")) - 1].get("name")
            if name not in output_dependencies:
                raise ValueError(f"output {name!r} has no declared dependencies")
            deps = sorted(index[d] for d in output_dependencies[name])
            unknown.set("dependencies", " ".join(str(d) for d in deps))
    initial = [i + 1 for i, sv in enumerate(variables)
               if (sv.get("causality") == "output" and sv.get("initial") in (None, "approx", "calculated"))
               or sv.get("causality") == "calculatedParameter"]
    if initial:
        node = SubElement(structure, "InitialUnknowns")
        for i in initial:
            unknown = SubElement(node, "Unknown", {"index": str(i)})
            name = variables[i - 1].get("name")
            if name in initial_dependencies:
                unknown.set("dependencies", " ".join(str(d) for d in sorted(index[k] for k in initial_dependencies[name])))
    return root


#: where ``<UnitDefinitions>`` goes: after these elements of ``fmiModelDescription`` (FMI 2.0 schema order)
_BEFORE_UNITS = ("ModelExchange", "CoSimulation")


def add_units(root: Element, units: Mapping[str, str],
              definitions: Mapping[str, Mapping[str, int]] = unit_table.DEFINITIONS) -> Element:
    """Set ``unit`` on each named Real variable and define the units used, in SI base-unit exponents.

    A name that is no Real variable, or a unit without a definition, is a ValueError: the build fails.
    """
    reals = {sv.get("name"): sv.find("Real") for sv in root.find("ModelVariables")}
    for name, unit in units.items():
        if reals.get(name) is None:
            raise ValueError(f"unit {unit!r} given for {name!r}, which is no Real variable")
        if unit not in definitions:
            raise ValueError(f"unit {unit!r} of {name!r} has no definition in models/units.py")
        reals[name].set("unit", unit)
    if units:
        node = Element("UnitDefinitions")
        for unit in sorted(set(units.values())):
            SubElement(SubElement(node, "Unit", {"name": unit}), "BaseUnit",
                       {k: str(v) for k, v in definitions[unit].items()})
        position = max((i + 1 for i, child in enumerate(root) if child.tag in _BEFORE_UNITS), default=0)
        root.insert(position, node)
    return root


#: the Python type of each FMI type's values, as pythonfmu converts them
_CONVERT = {Real: float, Integer: int, Boolean: bool}
#: a host that reads or writes ever new lists of value references gets no more plans than this
_MAX_PLANS = 256


class SlaveBase(Fmi2Slave):
    """A slave of this project: guarded steps, a complete model structure, its full state saved and serialized,
    its stored variables read and written by value reference without a Python call each.

    A subclass keeps its variables' values in ``self.values`` (a dict by name), declares its variables in
    ``__init__`` (``register_stored`` for those whose value is ``self.values[name]``) and sets:

    * ``output_dependencies``: each output -> the inputs it depends on directly ([]: a state);
    * ``initial_dependencies``: each output -> the knowns its value after initialization depends on (inputs,
      parameters, start values: the modelDescription's ``<InitialUnknowns>``);
    * ``variable_units``: each physical Real variable -> its unit (a name of ``models/units.py``), in the modelDescription;
    * ``state_attributes``: the attributes that make up its state, copied whole by fmi2GetFMUstate and
      fmi2SetFMUstate;
    * ``_advance(current_time, step_size)``: one communication step with the inputs held; an
      exception refuses the step (fmi2Discard, the traceback logged), never fmi2Fatal;
    * optionally ``_setup()``: checks at fmi2ExitInitializationMode (a ValueError fails it as
      fmi2Fatal with the reason in the log: ``check_setup``), and ``_restored()``: drops what is derived from the
      state after a restore (caches).
    """

    output_dependencies: Mapping[str, Sequence[str]] = {}
    initial_dependencies: Mapping[str, Sequence[str]] = {}
    variable_units: Mapping[str, str] = {}
    state_attributes: tuple[str, ...] = ()

    @abstractmethod
    def _advance(self, current_time: float, step_size: float) -> None:
        """One communication step with the inputs held."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict = {}
        #: value reference -> the name its value is stored under in ``self.values``, if so
        self._stored: dict[int, str] = {}
        #: ... and written there by a plain store (no setter of the slave's own)
        self._plain_writes: set[int] = set()
        self._read_plans: dict[tuple, list] = {}
        self._write_plans: dict[tuple, list] = {}

    def register_stored(self, var: ScalarVariable, setter: Callable[[Any], None] | None = None) -> None:
        """Register ``var`` with its value in ``self.values[var.name]``, read there by its getter.

        ``setter`` is the slave's own (a parameter that must be checked or rebuilt); without one a set stores
        the value converted to the variable's type, and ``set_real`` does so without a Python call.  A constant
        has no setter.
        """
        name, convert = var.name, _CONVERT[type(var)]
        plain = setter is None and var.variability != Fmi2Variability.constant
        var.getter = lambda: self.values[name]
        if setter is not None:
            var.setter = setter
        elif plain:
            var.setter = lambda v: self.values.__setitem__(name, convert(v))
        self.register_variable(var, nested=False)
        self._stored[var.value_reference] = name
        if plain:
            self._plain_writes.add(var.value_reference)

    def _plan(self, plans: dict, vrs: Sequence[int], kind: type, write: bool) -> list:
        """Per value reference: the ``self.values`` key (a str), or the variable's getter or setter.

        Checked as pythonfmu checks each call: an unknown reference is a KeyError, another type a TypeError.
        """
        key = tuple(vrs)
        plan = plans.get(key)
        if plan is None:
            plan = []
            for vr in key:
                var = self.vars[vr]
                if not isinstance(var, kind):
                    raise TypeError(f"Variable with valueReference={vr} is not of type {kind.__name__}!")
                direct = vr in self._plain_writes if write else vr in self._stored
                plan.append(self._stored[vr] if direct else (var.setter if write else var.getter))
            if len(plans) >= _MAX_PLANS:
                plans.clear()
            plans[key] = plan
        return plan

    def _read(self, vrs: Sequence[int], kind: type) -> list:
        convert, values = _CONVERT[kind], self.values
        return [convert(values[p] if p.__class__ is str else p())
                for p in self._plan(self._read_plans, vrs, kind, False)]

    def _write(self, vrs: Sequence[int], new: Sequence[Any], kind: type) -> None:
        convert, values = _CONVERT[kind], self.values
        for p, value in zip(self._plan(self._write_plans, vrs, kind, True), new):
            if p.__class__ is str:
                values[p] = convert(value)
            else:
                p(value)

    def get_real(self, vrs):
        return self._read(vrs, Real)

    def set_real(self, vrs, values):
        self._write(vrs, values, Real)

    def get_integer(self, vrs):
        return self._read(vrs, Integer)

    def set_integer(self, vrs, values):
        self._write(vrs, values, Integer)

    def get_boolean(self, vrs):
        return self._read(vrs, Boolean)

    def set_boolean(self, vrs, values):
        self._write(vrs, values, Boolean)

    def _setup(self) -> None:
        """Check the parameters before the first step; raise ValueError with the reason."""

    def _restored(self) -> None:
        """Forget what was derived from the state before a restore."""

    def exit_initialization_mode(self):
        check_setup(self, self._setup)

    def do_step(self, current_time, step_size):
        return guarded_step(self, self._advance, current_time, step_size)

    def to_xml(self, model_options=dict()):
        return add_units(complete_model_structure(super().to_xml(model_options), self.output_dependencies,
                                                  self.initial_dependencies), self.variable_units)

    def _get_fmu_state(self):
        return capture_state({name: getattr(self, name) for name in self.state_attributes})

    def _set_fmu_state(self, state):
        restore_state(self, state)
        self._restored()

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)
