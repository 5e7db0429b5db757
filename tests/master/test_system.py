"""master/system_spec.py: names only."""
from pathlib import Path

from cosim.master.system_spec import InstanceSpec, Source, SystemSpec, VariableRef
from cosim.models.signals import Sinusoid


def test_a_source_feeds_its_signal_or_the_signal_s_derivative():
    signal = Sinusoid(2.0, 3.0)
    target = VariableRef("c", "u")
    assert str(target) == "c.u"
    assert Source("s", target, signal).value(0.4) == signal.value(0.4)
    assert Source("s", target, signal, derivative=True).value(0.4) == signal.derivative(0.4)
    assert SystemSpec((InstanceSpec("c", Path("C.fmu")),), (), ()).instance_names() == ("c",)
