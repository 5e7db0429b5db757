"""The physics, the control law and the signals, written once.

Plain Python and numpy, no FMI: the FMU slaves, the master's tests and the
monolithic model all use these modules.  Only relative imports are allowed
inside this package, because ``cosim build-fmus`` copies it into every FMU
under a name unique to that FMU (see ``cosim.fmu_build``).
"""
