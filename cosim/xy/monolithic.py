"""The monolithic reference: the built-in closed loop as one ODE, solved by scipy.

Both stage axes, both adaptive fuzzy controllers and the scenario's sources
form one state vector, ``[x, x', the controller's states]`` per axis (76
states with the adaptive fuzzy controllers' theta, 6 with PID), whose
right-hand side is assembled from ``cosim.models``: the functions the FMU
slaves run, so no formula is written twice.  The model is built from the
same ``SystemSpec`` the co-simulation runs: the instances' parameter values
by FMI name and the same source signals.  An override therefore reaches both,
and a parameter the model does not know is refused rather than ignored.

Friction.  With ``sgn_epsilon > 0`` the friction is the smooth
``tanh(v/eps)`` form and the ODE is integrated as it is.  With the sharp
``sgn(v)`` (``sgn_epsilon = 0``) each axis is in one of three modes:
moving forward (+1), moving backward (-1), or stuck (0).  A moving axis is
integrated with its friction sign fixed, and the solver stops at the event
``v = 0``.  There the axis reverses if the drive torque overcomes static
friction towards the other side; otherwise it sticks.  This is Filippov's
sliding solution of ``v' = 0``, not the chattering of a fixed-step
integrator.  A stuck axis is released at the event where the torque
overcomes static friction in either direction.  The signals' breakpoints
(a step in a reference or a disturbance) end a solver segment too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping

import numpy as np

from cosim.errors import CosimError
from cosim.master.system_spec import Source, SystemSpec, VariableRef
from cosim.models import stage, units
from cosim.models.signals import Signal
from cosim.scenario.xy_setup import AXES
from cosim.xy.controller_models import ControllerModel, controller_model, refuse_unknown
from cosim.xy.names import MEASURED, STAGE, controller_name, position

if TYPE_CHECKING:                  # the command line's parser reads SOLVER_METHODS: no pandas for it (0.4 s)
    import pandas as pd

#: Settings of the stage FMU's own integration, which the monolithic model does not need.
STAGE_NUMERICS = ("integrator", "max_internal_step")
FORWARD, BACKWARD, STUCK = 1, -1, 0
MAX_EVENTS = 100_000
SOLVER_METHODS = ("DOP853", "RK45", "Radau", "BDF", "LSODA")


class MonolithicError(CosimError):
    """The monolithic model cannot represent the system, or its solver failed."""


@dataclass(frozen=True)
class SolverSettings:
    method: str = "DOP853"
    rtol: float = 1e-10
    atol: float = 1e-12
    max_step: float = math.inf

    def __post_init__(self) -> None:
        if self.method not in SOLVER_METHODS:
            raise MonolithicError(f"solver method {self.method!r}: expected one of {', '.join(SOLVER_METHODS)}")
        for name in ("rtol", "atol", "max_step"):
            value = getattr(self, name)
            if not value > 0.0:
                raise MonolithicError(f"solver {name} must be > 0, got {value!r}")

    def loosened(self, factor: float) -> "SolverSettings":
        """The same solver with tolerances ``factor`` times looser (to estimate the error)."""
        return replace(self, rtol=self.rtol * factor, atol=self.atol * factor)


@dataclass(frozen=True)
class AxisLoop:
    """One axis of the closed loop: its plant, its controller and the sources feeding them."""

    axis: str
    plant: stage.AxisParameters
    controller: ControllerModel
    initial_state: np.ndarray            # [x, x', the controller's states]
    reference_position: Source
    reference_velocity: Source
    disturbance: Source
    #: (parameter name, source) for plant parameters that follow a signal
    varying: tuple[tuple[str, Source], ...] = ()
    #: added to the position the controller measures (the connection's perturbation)
    measurement_noise: Signal | None = None

    def measured(self, t: float, y: np.ndarray) -> tuple[float, float]:
        noise = 0.0 if self.measurement_noise is None else self.measurement_noise.value(t)
        return y[0] + noise, y[1]

    @property
    def sharp_friction(self) -> bool:
        return self.plant.sgn_epsilon == 0.0

    def plant_at(self, t: float) -> stage.AxisParameters:
        if not self.varying:
            return self.plant
        return self.plant.with_values(**{name: source.value(t) for name, source in self.varying})

    def accelerations_at_rest(self, t: float, y: np.ndarray) -> tuple[float, float]:
        """theta'' at ``v = 0`` on the forward and on the backward friction branch."""
        u, load = self.drive(t, y)
        plant = self.plant_at(t)
        return (stage.acceleration(0.0, u, load, plant, FORWARD),
                stage.acceleration(0.0, u, load, plant, BACKWARD))

    @property
    def size(self) -> int:
        return len(self.initial_state)

    def drive(self, t: float, y: np.ndarray) -> tuple[float, float]:
        """Command ``i_q`` and load torque at time ``t`` for this axis' slice ``y``."""
        reference = (self.reference_position.value(t), self.reference_velocity.value(t))
        return self.controller.evaluate(reference, self.measured(t, y), y[2:])[0], self.disturbance.value(t)

    def derivative(self, t: float, y: list[float], mode: int | None) -> list[float]:
        """dy/dt of this axis' slice ``y`` (plain floats: the solver's arrays cost numpy's scalar arithmetic in
        every formula, for the same numbers)."""
        reference = (self.reference_position.value(t), self.reference_velocity.value(t))
        u, rate = self.controller.evaluate(reference, self.measured(t, y), y[2:])
        if mode == STUCK:
            return [0.0, 0.0, *rate]
        return [y[1], stage.acceleration(y[1], u, self.disturbance.value(t), self.plant_at(t), mode), *rate]


def _plant(params: Mapping[str, float | int], axis: str) -> tuple[stage.AxisParameters, tuple[float, float]]:
    start = (float(params.get(f"{axis}.position_start", stage.INITIAL_STATE[0])),
             float(params.get(f"{axis}.velocity_start", stage.INITIAL_STATE[1])))
    try:
        return stage.axis_parameters(params, axis), start
    except ValueError as exc:
        raise MonolithicError(f"instance {STAGE!r}, {axis} axis: {exc}") from None


def _stage_parameter_names() -> set[str]:
    per_axis = (*stage.PARAMETER_NAMES, "position_start", "velocity_start")
    return {*STAGE_NUMERICS, *(f"{a}.{n}" for a in AXES for n in per_axis)}


class ClosedLoopModel:
    """The built-in X-Y system (stage, ``controller_x``, ``controller_y``) as one ODE."""

    def __init__(self, loops: tuple[AxisLoop, ...], system: SystemSpec) -> None:
        self.loops = loops
        self.system = system
        ends = np.cumsum([loop.size for loop in loops])
        self._slices = [slice(int(end - loop.size), int(end)) for loop, end in zip(loops, ends)]

    @classmethod
    def from_system(cls, system: SystemSpec) -> "ClosedLoopModel":
        instances = {i.name: i for i in system.instances}
        expected = {STAGE, *(controller_name(a) for a in AXES)}
        if set(instances) != expected:
            raise MonolithicError(f"the monolithic model covers the built-in X-Y system (instances "
                                  f"{', '.join(sorted(expected))}); this system has {', '.join(sorted(instances))}")
        wanted = {(VariableRef(STAGE, f"{a}.{q}"), VariableRef(controller_name(a), q))
                  for a in AXES for q in MEASURED}
        wanted |= {(VariableRef(controller_name(a), "i_q"), VariableRef(STAGE, f"{a}.i_q")) for a in AXES}
        found = {(c.source, c.target) for c in system.connections}
        if found != wanted:
            raise MonolithicError("the monolithic model covers the built-in X-Y connections only; "
                                  f"different: {sorted(map(str, (t for _, t in found ^ wanted)))}")
        sources = {s.target: s for s in system.sources}
        stage_params = instances[STAGE].parameters
        try:
            refuse_unknown(stage_params, _stage_parameter_names(), STAGE)
        except CosimError as exc:
            raise MonolithicError(str(exc)) from None
        loops = []
        for axis in AXES:
            ctrl = controller_name(axis)
            plant, start = _plant(stage_params, axis)
            try:
                controller = controller_model(Path(instances[ctrl].fmu).stem, instances[ctrl].parameters, ctrl)
            except CosimError as exc:
                raise MonolithicError(str(exc)) from None
            feeds = {}
            for role, target in (("reference_position", VariableRef(ctrl, "reference_position")),
                                 ("reference_velocity", VariableRef(ctrl, "reference_velocity")),
                                 ("disturbance", VariableRef(STAGE, f"{axis}.T_L"))):
                if target not in sources:
                    raise MonolithicError(f"input {target} has no source; the monolithic model needs one")
                feeds[role] = sources[target]
            varying = tuple((target.variable.split(".", 1)[1], source) for target, source in sources.items()
                            if target.instance == STAGE and target.variable.startswith(f"{axis}.")
                            and target.variable.split(".", 1)[1] in stage.PARAMETER_NAMES)
            if any(name == "sgn_epsilon" for name, _ in varying):
                raise MonolithicError("sgn_epsilon cannot follow a signal in the monolithic model")
            noise = [c.perturbation for c in system.connections if c.target == VariableRef(ctrl, "position")]
            if any(c.perturbation for c in system.connections if c.target != VariableRef(ctrl, "position")
                   and c.target.instance == ctrl):
                raise MonolithicError(f"{ctrl}: the monolithic model adds noise to the measured position only")
            loops.append(AxisLoop(axis, plant, controller, np.concatenate((start, controller.initial_state())),
                                  **feeds, varying=varying, measurement_noise=noise[0] if noise else None))
        return cls(tuple(loops), system)

    def breakpoints_in(self, start: float, end: float) -> tuple[float, ...]:
        """Where a source or a measurement noise jumps (or its slope does) inside ``(start, end)``."""
        signals = [s.signal for s in self.system.sources]
        signals += [c.perturbation for c in self.system.connections if c.perturbation is not None]
        return tuple(sorted({t for signal in signals for t in signal.breakpoints(start, end)}))

    @property
    def initial_state(self) -> np.ndarray:
        return np.concatenate([loop.initial_state for loop in self.loops])

    def slices(self) -> list[slice]:
        return self._slices

    def derivative(self, t: float, y: np.ndarray, modes: tuple[int | None, ...]) -> np.ndarray:
        """dy/dt with each axis' friction mode (None: ``sgn`` evaluated from ``v``)."""
        values, dy = y.tolist(), []
        for loop, part, mode in zip(self.loops, self._slices, modes):
            dy += loop.derivative(t, values[part], mode)
        return np.array(dy)

    # -- recorded signals --------------------------------------------------------------------
    def signal(self, name: str) -> Callable[[float, np.ndarray], float]:
        """A recorded column of the co-simulation, as a function of (t, y)."""
        for k, (loop, part) in enumerate(zip(self.loops, self.slices())):
            a, ctrl = loop.axis, controller_name(loop.axis)
            if name == position(a):
                return lambda t, y, o=part.start: y[o]
            if name == f"{STAGE}.{a}.velocity":
                return lambda t, y, o=part.start: y[o + 1]
            if name == f"{ctrl}.i_q":
                return lambda t, y, loop=loop, part=part: loop.drive(t, y[part])[0]
            for i, state in enumerate(loop.controller.state_names):
                if name == f"{ctrl}.{state}":
                    return lambda t, y, o=part.start + 2 + i: y[o]
        for source in self.system.sources:
            if name == source.name:
                return lambda t, y, s=source: s.value(t)
        raise MonolithicError(f"recorded variable {name!r} has no counterpart in the monolithic model")

    def column_units(self, columns: list[str]) -> dict[str, str]:
        """``time`` and each of ``columns`` that has a unit -> its unit, from the tables the FMUs declare theirs
        from (``cosim.models``): this model never reads an FMU.  A source's column has its target's unit, as
        in a co-simulation (``cosim.master.declared_units.column_units``)."""
        found = {"time": units.TIME}
        for loop in self.loops:
            found.update({f"{STAGE}.{loop.axis}.{name}": unit for name, unit in stage.VARIABLE_UNITS.items()})
            found.update({f"{controller_name(loop.axis)}.{name}": unit
                          for name, unit in loop.controller.variable_units.items()})
        for source in self.system.sources:
            if str(source.target) in found:
                found[source.name] = found[str(source.target)]
        return {c: found[c] for c in ("time", *columns) if c in found}

    def columns(self, record: tuple[str, ...] = ()) -> list[str]:
        """The co-simulation's columns: connected outputs, then sources, then ``record``."""
        outputs: list[str] = []
        for instance in self.system.instance_names():
            for c in self.system.connections:
                name = str(c.source)
                if c.source.instance == instance and name not in outputs:
                    outputs.append(name)
        return outputs + [s.name for s in self.system.sources] + list(record)


@dataclass
class MonolithicSolution:
    times: np.ndarray
    states: np.ndarray                # (len(times), 76)
    complete: bool
    reason: str | None
    events: list[tuple[float, str, str]]   # (time, axis, what)
    rhs_evaluations: int


class _Stopped(Exception):
    """Raised from the right-hand side to leave solve_ivp when a stop was requested."""


def _initial_mode(loop: AxisLoop, t: float, y: np.ndarray) -> int | None:
    if not loop.sharp_friction:
        return None
    if y[1] > 0.0:
        return FORWARD
    if y[1] < 0.0:
        return BACKWARD
    return _mode_at_rest(*loop.accelerations_at_rest(t, y))


def _mode_at_rest(a_forward: float, a_backward: float, leaving: int | None = None) -> int:
    """Where an axis at ``v = 0`` goes: forward, backward, or it sticks."""
    if a_forward > 0.0 and leaving != FORWARD:
        return FORWARD
    if a_backward < 0.0 and leaving != BACKWARD:
        return BACKWARD
    return STUCK


def _events(model: ClosedLoopModel, modes: tuple[int | None, ...], source_time: Callable[[float], float]):
    """Terminal event functions for the present modes, with what each one means."""
    events, meaning = [], []
    for k, (loop, part, mode) in enumerate(zip(model.loops, model.slices(), modes)):
        if mode in (FORWARD, BACKWARD):
            def velocity(t, y, o=part.start):
                return y[o + 1]
            velocity.terminal, velocity.direction = True, -mode
            events.append(velocity)
            meaning.append((k, "velocity zero"))
        elif mode == STUCK:
            for branch, direction, what in ((0, 1.0, "released forward"), (1, -1.0, "released backward")):
                def release(t, y, loop=loop, part=part, branch=branch):
                    return loop.accelerations_at_rest(source_time(t), y[part])[branch]
                release.terminal, release.direction = True, direction
                events.append(release)
                meaning.append((k, what))
    return events, meaning


def solve(model: ClosedLoopModel, times: np.ndarray, settings: SolverSettings = SolverSettings(),
          should_stop: Callable[[], bool] = lambda: False) -> MonolithicSolution:
    """Integrate from ``times[0]`` and return the states at every point of ``times``.

    Never raises for a solver failure or a stop request (``should_stop`` is
    polled at every right-hand-side evaluation): the solution says how far it
    got, up to the last completed segment.
    """
    from scipy.integrate import solve_ivp  # here, not at import: a co-simulation's start-up skips scipy (0.5 s)

    times = np.asarray(times, dtype=float)
    t, y = float(times[0]), model.initial_state.copy()
    modes = tuple(_initial_mode(loop, t, y[part]) for loop, part in zip(model.loops, model.slices()))
    out_t, out_y = [times[:1]], [y[None, :].copy()]
    next_index = 1
    events: list[tuple[float, str, str]] = []
    evaluations = 0
    end = float(times[-1])
    breakpoints = model.breakpoints_in(t, end)
    while t < end:
        segment_end = next((b for b in breakpoints if b > t), end)
        # Sources are read at the segment's left limit of a breakpoint, so a jump acts from it on.
        left = np.nextafter(segment_end, -math.inf) if segment_end < end else segment_end

        def source_time(s: float, left=left) -> float:
            return min(s, left)

        def rhs(s: float, state: np.ndarray, modes=modes) -> np.ndarray:
            if should_stop():
                raise _Stopped
            return model.derivative(source_time(s), state, modes)

        event_functions, meaning = _events(model, modes, source_time)
        wanted = times[next_index:][times[next_index:] <= segment_end]
        # The segment's end is evaluated too: with t_eval, solve_ivp returns no other final state.
        t_eval = wanted if wanted.size and wanted[-1] == segment_end else np.append(wanted, segment_end)
        try:
            sol = solve_ivp(rhs, (t, segment_end), y, method=settings.method, t_eval=t_eval,
                            events=event_functions or None, rtol=settings.rtol, atol=settings.atol,
                            max_step=settings.max_step)
        except _Stopped:
            return _solution(out_t, out_y, False, f"interrupted after t = {t:.6g} s", events, evaluations)
        evaluations += sol.nfev
        kept = min(len(sol.t), wanted.size)
        if kept:
            out_t.append(sol.t[:kept])
            out_y.append(sol.y[:, :kept].T)
            next_index += kept
        if sol.status < 0:
            return _solution(out_t, out_y, False, f"solver {settings.method} failed after t = {t:.6g} s: "
                             f"{sol.message}", events, evaluations)
        if sol.status == 1:                       # a terminal event
            fired = next(i for i, te in enumerate(sol.t_events) if te.size)
            t, y = float(sol.t_events[fired][0]), sol.y_events[fired][0].copy()
            k, what = meaning[fired]
            modes = _after_event(model, modes, k, what, t, y)
            events.append((t, model.loops[k].axis, f"{what} -> {_MODE_NAMES[modes[k]]}"))
            if len(events) > MAX_EVENTS:
                return _solution(out_t, out_y, False, f"more than {MAX_EVENTS} friction events by t = {t:.6g} s "
                                 f"(Zeno behaviour?)", events, evaluations)
        else:
            t, y = segment_end, sol.y[:, -1].copy()
            before, modes = modes, _after_breakpoint(model, modes, t, y)
            events += [(t, loop.axis, f"released at a source jump -> {_MODE_NAMES[new]}")
                       for loop, old, new in zip(model.loops, before, modes) if old != new]
    return _solution(out_t, out_y, True, None, events, evaluations)


_MODE_NAMES = {FORWARD: "forward", BACKWARD: "backward", STUCK: "stuck", None: "smooth"}


def _after_event(model: ClosedLoopModel, modes, k: int, what: str, t: float, y: np.ndarray):
    part = model.slices()[k]
    loop = model.loops[k]
    if what == "velocity zero":
        y[part.start + 1] = 0.0
        new = _mode_at_rest(*loop.accelerations_at_rest(t, y[part]), leaving=modes[k])
    else:
        new = FORWARD if what == "released forward" else BACKWARD
    return modes[:k] + (new,) + modes[k + 1:]


def _after_breakpoint(model: ClosedLoopModel, modes, t: float, y: np.ndarray):
    """A stuck axis may be released by a jump in its sources."""
    return tuple(_mode_at_rest(*loop.accelerations_at_rest(t, y[part])) if mode == STUCK else mode
                 for loop, part, mode in zip(model.loops, model.slices(), modes))


def _solution(out_t, out_y, complete, reason, events, evaluations) -> MonolithicSolution:
    return MonolithicSolution(np.concatenate(out_t), np.concatenate(out_y), complete, reason, events, evaluations)


def to_dataframe(model: ClosedLoopModel, solution: MonolithicSolution, record: tuple[str, ...] = ()) -> pd.DataFrame:
    """The solution with the co-simulation's column names, at the solution's times."""
    import pandas as pd

    columns = model.columns(record)
    functions = [model.signal(c) for c in columns]
    data = np.array([[f(t, y) for f in functions] for t, y in zip(solution.times, solution.states)])
    frame = pd.DataFrame(data.reshape(len(solution.times), len(columns)), columns=columns)
    frame.insert(0, "time", solution.times)
    return frame
