"""The FMI layer: FMU archives, instances driven through fmpy, ports of variables, pythonfmu's exit trap."""
