"""Certified bounds: interval arithmetic, Bernstein kinematic bounds, dynamics, torque bounds (Sec. IV)."""
