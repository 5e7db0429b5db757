"""Everything specific to the X-Y stage: its names, the built-in system, eq. 21, the figures like Fig. 1,
and the same closed loop as one ODE (the monolithic model)."""
