"""Spline deformation of a stored motion to new boundary conditions (eqs. 13-18)."""
