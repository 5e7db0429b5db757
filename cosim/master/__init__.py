"""The co-simulation master, in the layers libcosim has: a names-only system, the FMI layer, an execution,
pluggable algorithms, manipulators and observers, on integer time.  It knows nothing of scenario files or of
the X-Y stage, and imports nothing from the packages above it."""
