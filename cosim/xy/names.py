"""The names of the built-in X-Y system, in one place: its instances, their wiring and the recorded columns.

    stage.<a>.position -> controller_<a>.position     (and velocity)
    controller_<a>.i_q -> stage.<a>.i_q
    sources: reference.<a>.position and reference.<a>.velocity -> controller_<a>,
             disturbance.<a> -> stage.<a>.T_L

``<a>`` is each of the scenario language's axes (``x``, ``y``).  The studies,
the plots, eq. 21 and the monolithic model read the columns by these names.
"""
from __future__ import annotations

from cosim.scenario.xy_setup import AXES

STAGE = "stage"
#: the stage FMU's model name
STAGE_MODEL = "XYStage"
#: what each controller measures of its axis (stage output = controller input of the same name)
MEASURED = ("position", "velocity")


def controller_name(axis: str) -> str:
    return f"controller_{axis}"


def position(axis: str) -> str:
    """The recorded column of an axis' position."""
    return f"{STAGE}.{axis}.position"


def reference(axis: str) -> str:
    """The recorded column of an axis' reference position."""
    return f"reference.{axis}.position"


def reference_velocity(axis: str) -> str:
    return f"reference.{axis}.velocity"


def disturbance(axis: str) -> str:
    return f"disturbance.{axis}"


#: the stage positions: what ``cosim compare`` and ``cosim crosscheck`` compare
POSITIONS = tuple(position(a) for a in AXES)
#: what eq. 21 and the figures like Fig. 1 need (a custom system without them gets neither)
FIGURE_COLUMNS = (*(reference(a) for a in AXES), *POSITIONS)
