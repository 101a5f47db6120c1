"""MuJoCo air-table simulation of the volley cell."""
