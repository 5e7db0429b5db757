"""master/feeds.py: the order in which an instance's inputs are filled."""
from cosim.master.feeds import ConnectionFeed, InstanceInputs
from cosim.master.fmi.port import doubles
from cosim.master.history import OutputHistory


class Port:
    def __init__(self, names):
        self.names = tuple(names)
        self.values = doubles(len(names))
        self.sent = []

    def flush(self):
        self.sent.append(self.values[:])


def test_connections_then_offsets_then_assigned_values():
    history = OutputHistory(2)
    history.push(0, [1.0, 2.0])
    port = Port(["a", "b", "c"])
    inputs = InstanceInputs(port, [ConnectionFeed(history, 0, (0, 1), (1, 0))])
    inputs.offsets[0] = 0.5           # noise on a connected input
    inputs.offsets[1] = 0.25
    inputs.assigned[1] = 9.0          # a pin wins over the connection and its offset
    inputs.assigned[2] = 3.0          # a source
    inputs.fill(None, 0, 1)
    assert port.sent == [[2.5, 9.0, 3.0]]
    assert inputs.position("c") == 2 and inputs.position("d") is None
    inputs.clear()
    inputs.fill(None, 0, 1)
    assert port.sent[-1] == [2.0, 1.0, 3.0]       # c keeps its buffer value: nothing writes it now


def test_an_instance_without_inputs_sends_nothing():
    port = Port([])
    InstanceInputs(port, []).fill(None, 0, 1)
    assert port.sent == []
