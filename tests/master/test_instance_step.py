"""master/instance_step.py: one instance's fused step (Gauss-Seidel or Jacobi) against the primitives it replaces."""
import pytest

from cosim.errors import FmuError
from cosim.master.feeds import ConnectionFeed, InstanceInputs
from cosim.master.fmi.port import doubles
from cosim.master.history import DEPTH, LINEAR, OutputHistory
from cosim.master.instance_step import instance_step
from cosim.master.timebase import TimeBase


class Port:
    def __init__(self, names, log, fail=False):
        self.names, self.values, self.log, self.fail = tuple(names), doubles(len(names)), log, fail

    def flush(self):
        if self.fail:
            raise FmuError("instance 'i': fmi2SetReal failed with status 3 (error).")
        self.log.append(("sent", self.values[:]))

    def read(self):
        self.values[:] = [10.0 * len(self.log), -1.0]
        return self.values


class Instance:
    def __init__(self, log):
        self.log = log

    def do_step(self, time, step):
        self.log.append(("step", time, step))


def _step(feeds, fail=False, from_start=False):
    log = []
    inputs = InstanceInputs(Port(["u", "v", "w"], log, fail), feeds)
    outputs, history = Port(["y", "z"], log), OutputHistory(2)
    history.push(0, [0.0, 0.0])
    return log, inputs, history, instance_step(Instance(log), inputs, outputs, history, TimeBase(0.5, 1.0),
                                               from_start)


def test_held_inputs_offsets_and_assigned_values_then_the_step_then_the_outputs_into_the_history():
    producer = OutputHistory(2)
    producer.push(0, [1.0, 2.0])
    producer.push(2, [3.0, 4.0])
    log, inputs, history, step = _step([ConnectionFeed(producer, 0, (0, 1), (1, 0))])
    inputs.offsets[0] = 0.5
    inputs.assigned[1] = 9.0
    inputs.assigned[2] = 7.0
    step(4, 2)
    assert log == [("sent", [4.5, 9.0, 7.0]), ("step", 3.0, 1.0)]
    assert history.ticks == [0, 6] and history.samples[-1] == [20.0, -1.0]
    for k in range(DEPTH):
        step(6 + k, 1)
    assert history.ticks == [7, 8, 9, 10]                 # DEPTH samples kept, the oldest dropped


def test_a_linear_feed_goes_through_the_general_writer():
    producer = OutputHistory(1)
    producer.push(0, [1.0])
    producer.push(1, [2.0])
    log, _, _, step = _step([ConnectionFeed(producer, LINEAR, (0,), (0,))])
    step(1, 1)
    assert log[0] == ("sent", [2.5, 0.0, 0.0])           # the line's mean over [1, 2]


@pytest.mark.parametrize("from_start, sent", [(False, [3.0, 30.0, 2.5]), (True, [1.0, 10.0, 1.0])])
def test_jacobi_takes_the_samples_at_or_before_the_step_start_gauss_seidel_the_newest(from_start, sent):
    """As ``set_inputs`` with ``latest_tick`` the start: a producer that already stepped past it (sample at
    tick 2) feeds its sample of tick 0; the linear feed (the line's mean over [1, 2] from both samples) drops to
    a hold with one usable sample."""
    producer = OutputHistory(2)
    producer.push(0, [1.0, 10.0])
    producer.push(2, [3.0, 30.0])
    log, _, _, step = _step([ConnectionFeed(producer, 0, (0, 1), (0, 1))], from_start=from_start)
    step(1, 1)
    linear_step = _step([ConnectionFeed(producer, LINEAR, (2,), (0,))], from_start=from_start)
    linear_step[3](1, 1)
    assert log[0] == ("sent", sent[:2] + [0.0]) and linear_step[0][0] == ("sent", [0.0, 0.0, sent[2]])


def test_a_failing_call_of_the_step_names_its_time_and_length():
    _, _, history, step = _step([], fail=True)
    with pytest.raises(FmuError, match=r"^at t = 2 s \(step 1 s\): instance 'i': fmi2SetReal failed"):
        step(2, 2)
    assert history.ticks == [0]
