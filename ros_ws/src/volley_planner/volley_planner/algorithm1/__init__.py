"""Algorithm 1: deform, certify, refine, over the database candidates."""
