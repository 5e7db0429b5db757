"""FMI 2.0 co-simulation of an X-Y linear stage under adaptive fuzzy control."""

__version__ = "0.1.0"
