"""The system in other FMI tools: SSP and OSP export, and the crosscheck against other masters."""
