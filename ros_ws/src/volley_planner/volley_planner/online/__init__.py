"""Algorithm 1 online: timing, re-deformation, stops and the controller handshake."""
