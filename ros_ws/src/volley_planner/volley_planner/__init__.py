"""Pure numpy planning library of the volley cell (spline deformation, feasibility bounds, dynamics, motion database) and its nodes."""
